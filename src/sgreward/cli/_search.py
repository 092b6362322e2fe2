"""``sgreward search``: the paper's readings searched on Optuna (:mod:`sgreward.sweep.search`)."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from sgreward._io import output_folder
from sgreward.cli._args import bounded_int
from sgreward.cli._sweep import add_backend_options
from sgreward.sweep.search import load_search, run_search

__all__ = ["add_search_parser", "search"]

DESCRIPTION = """\
Search the readings of the paper (configs/searches/*.toml; layout in sgreward.sweep.search)
with Optuna: each trial is one combination of the searched fields, run at the screen's
seeds as a sweep cell; its fidelity score to Tables 5-7 is the objective and each of the
paper's eight results of section 4.4 is a constraint. The best candidates are then run
again at the confirmation's seeds. Writes into DIR: study.sqlite3 (the Optuna study:
resumable, `optuna-dashboard sqlite:///DIR/study.sqlite3`), runs/tasks/ (every task, cached
by its key: rerunning the command after a stop runs only what is missing), search.json
and search.md (the trials ranked, the confirmed candidates and the chosen one). DIR is
locked while the search runs; its study keeps the search file's digest, and a study of
another search file (or not of this program) is refused unless --fresh is given.
"""


def add_search_parser(sub: Any) -> None:
    """Register ``search`` on an ``argparse`` sub-parser collection."""
    p = sub.add_parser(
        "search",
        help="search the paper's readings on Optuna (the eight results as constraints)",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("search_file", metavar="SEARCH.toml", help="the search file")
    add_backend_options(p)
    p.add_argument(
        "--trials",
        type=bounded_int(1, 10_000, "Optuna trials"),
        default=None,
        help="override the file's number of screened trials (a quick try)",
    )
    p.add_argument(
        "--seeds",
        type=bounded_int(1, 1000, "seeds of the screen"),
        default=None,
        help="override the file's screen seeds",
    )
    p.add_argument(
        "--fresh",
        action="store_true",
        help="DIR's study is of another search file: delete it and start afresh (the cached "
        "tasks are kept)",
    )
    p.set_defaults(func=search)


def search(args: argparse.Namespace) -> int:
    """Run the search described by parsed arguments; returns the exit status."""
    spec = load_search(args.search_file)
    changes = {k: v for k, v in (("trials", args.trials), ("seeds", args.seeds)) if v is not None}
    if changes:
        import dataclasses

        spec = dataclasses.replace(spec, **changes)
    start = time.perf_counter()

    def progress(line: str) -> None:
        print(f"[{time.perf_counter() - start:7.1f} s] {line}", file=sys.stderr, flush=True)

    with output_folder(args.out, replaces=False):  # locked for the search's lifetime
        report = run_search(
            spec,
            args.out,
            on_trial=progress,
            fresh=args.fresh,
            backend=args.backend,
            jobs=args.jobs,
            scheduler=args.scheduler,
            progress=False,
        )
    chosen = report["chosen"]
    summary = "none confirmed" if chosen is None else f"{chosen['held']} of 8, {chosen['values']}"
    print(
        f"wrote {args.out}/ in {time.perf_counter() - start:.1f} s: "
        f"{len(report['screened'])} trials screened, {len(report['confirmed'])} confirmed; "
        f"chosen: {summary}; see {args.out / 'search.md'}"
    )
    return 0
