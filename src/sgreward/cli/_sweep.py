"""``sgreward sweep``: a parameter sweep of the paper's experiment from a sweep file."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from sgreward._io import output_folder, write_atomic
from sgreward.cli._args import bounded_int
from sgreward.errors import ConfigError
from sgreward.sweep import BACKENDS, load_sweep, run_sweep, write_sweep
from sgreward.sweep.run import check_scheduler

__all__ = ["add_backend_options", "add_sweep_parser", "sweep"]

DESCRIPTION = """\
Run a sweep file (configs/sweeps/*.toml; layout in sgreward.sweep.spec): every cell
(a combination of the varied fields' values) at every seed, one task per (cell, seed),
each training all the cell's reward designs. Writes into DIR: results.csv (one row per
cell x seed x design: summary metrics, fidelity to the paper, which of the paper's eight
results R1-R8 hold in that seed), sweep.md (per cell: means and 95% intervals, the pooled
fidelity score and the seeds in which each result holds), <field>.png per varied field,
sweep.toml (a copy of the sweep file) and sweep.json (its digest and the task of every
cell and seed). Each task's result is saved under DIR/tasks/ as soon as it is done:
rerunning the same command after an interruption runs only the missing tasks. The same
sweep gives a byte-identical results.csv on every backend and any number of workers.
"""


def add_backend_options(p: argparse.ArgumentParser) -> None:
    """``--out``, ``--backend``, ``--scheduler`` and ``--jobs``, as sweep and search take them."""
    p.add_argument("--out", type=Path, required=True, help="results folder (resumable)")
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="loky",
        help="loky: processes on this machine (default); dask: a Dask cluster (a "
        "LocalCluster of --jobs workers, or --scheduler); needs sgreward[dask]",
    )
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="a running Dask scheduler")
    p.add_argument(
        "--jobs",
        type=bounded_int(1, 1024, "worker processes"),
        default=None,
        help="workers (default: one per core)",
    )


def add_sweep_parser(sub: Any) -> None:
    """Register ``sweep`` on an ``argparse`` sub-parser collection."""
    p = sub.add_parser(
        "sweep",
        help="run a parameter sweep (cells x seeds) on this machine or a Dask cluster",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("sweep_file", metavar="SWEEP.toml", help="the sweep file")
    add_backend_options(p)
    p.add_argument(
        "--allow-changed",
        action="store_true",
        help="DIR was made by a different sweep file: reuse its unchanged tasks",
    )
    for name, what in (
        ("seeds", "seeds 0..N-1"),
        ("trials", "trials per run"),
        ("probes", "probes per branch action"),
    ):
        p.add_argument(
            f"--{name}",
            type=bounded_int(1, 1000 if name != "trials" else 10**6, what),
            default=None,
            help=f"override the file's {what} (a quick try; said in sweep.md)",
        )
    p.add_argument("--no-plots", action="store_true", help="do not draw the per-field plots")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=sweep)


def sweep(args: argparse.Namespace) -> int:
    """Run the sweep described by parsed arguments; returns the exit status."""
    overrides = {k: getattr(args, k) for k in ("seeds", "trials", "probes")}
    overrides = {k: v for k, v in overrides.items() if v is not None}
    spec = load_sweep(args.sweep_file, overrides)
    if args.scheduler is not None:
        check_scheduler(args.scheduler)  # before anything is created
    try:
        source = Path(args.sweep_file).read_bytes()
    except OSError as exc:
        raise ConfigError(f"{args.sweep_file}: cannot read: {exc.strerror}") from None
    with output_folder(args.out, replaces=False):  # a sweep resumes in its folder
        start = time.perf_counter()
        result = run_sweep(
            spec,
            args.out,
            backend=args.backend,
            jobs=args.jobs,
            scheduler=args.scheduler,
            allow_changed=args.allow_changed,
            progress=not args.no_progress and None,
        )
        write_atomic(args.out / "sweep.toml", source)
        write_sweep(result, args.out, plots=not args.no_plots)
        if overrides:
            note = ", ".join(f"--{k} {v}" for k, v in overrides.items())
            md = args.out / "sweep.md"
            text = md.read_text(encoding="utf-8")
            write_atomic(md, f"{text}\nRun with {note}, overriding the sweep file.\n".encode())
    print(
        f"wrote {args.out}/ in {time.perf_counter() - start:.1f} s: {len(spec.cells)} cells x "
        f"{len(spec.seeds)} seeds; ran {result.ran} of {result.total} tasks "
        f"({result.total - result.ran} were done)"
        + (
            f"; {result.rejected} task files failed their check and were run again"
            if result.rejected
            else ""
        )
        + f"; see {args.out / 'sweep.md'}"
    )
    return 0
