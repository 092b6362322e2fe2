"""``sgreward evaluate``: replay a recorded sensor log through SGR (command line).

A thin layer over :func:`sgreward.replay.evaluate_log` and
:func:`sgreward.replay.report.write_replay`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sgreward._io import STDIN, output_folder
from sgreward.config import load_config
from sgreward.engines import ENGINES, make_generator
from sgreward.registry import integration_names
from sgreward.replay.log import evaluate_log
from sgreward.replay.report import write_replay

__all__ = ["add_evaluate_parser", "run_evaluate"]


def add_evaluate_parser(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser],
) -> argparse.ArgumentParser:
    """Register ``sgreward evaluate`` (its ``func`` is :func:`run_evaluate`)."""
    p = subparsers.add_parser(
        "evaluate",
        help="replay a recorded sensor log (CSV) through SGR",
        description=(
            "Evaluate every action of a recorded sensor log with SGR. The CSV has a header "
            "row and a column per sensor named as in the config (other columns are ignored). "
            "Writes actions.csv, evaluations.png, config.toml and summary.json into --out."
        ),
    )
    p.add_argument("log", metavar="LOG.csv", help="the sensor log (a file, or - for stdin)")
    p.add_argument("--config", required=True, metavar="FILE", help="the SGR config (TOML)")
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument(
        "--inputs-per-action", type=int, metavar="N", help="a fixed number of rows per action"
    )
    group.add_argument(
        "--action-column",
        metavar="NAME",
        help="a column labelling the action; a new action starts where the label changes",
    )
    p.add_argument("--time-column", metavar="NAME", help="a column of times, reported per action")
    p.add_argument(
        "--integration",
        choices=integration_names(),  # sgreward.registry.INTEGRATIONS
        help="override the config's integration method (the paper's: logarithmic, Eq. 16, "
        "or weighted_average, Eq. 15)",
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="fast",
        help="evaluation engine (default: fast; reference: the literal per-input loop)",
    )
    p.add_argument("--out", metavar="DIR", help="output directory (default: ./<log name>-sgr)")
    p.add_argument("--skip-bad", action="store_true", help="skip malformed rows and count them")
    p.add_argument("--no-plot", action="store_true", help="do not draw evaluations.png")
    p.set_defaults(func=run_evaluate)
    return p


def run_evaluate(args: argparse.Namespace) -> int:
    """``sgreward evaluate``: returns 0; raises :class:`~sgreward.SGRError` on bad input."""
    log = Path(args.log)  # "-" is standard input (sgreward._io.open_log)
    stem = "stdin" if args.log == STDIN else log.stem
    out = Path(args.out) if args.out else Path.cwd() / f"{stem}-sgr"
    config = load_config(args.config)
    generator = make_generator(config, args.integration, args.engine)
    with output_folder(out):  # checked before reading; removed if the run fails and it is empty
        replay = evaluate_log(
            log,
            generator,
            inputs_per_action=args.inputs_per_action,
            action_column=args.action_column,
            skip_bad=args.skip_bad,
            time_column=args.time_column,
        )
        summary = write_replay(replay, out, config, plot=not args.no_plot)
    if summary["skipped"]:
        print(
            f"sgreward evaluate: skipped {summary['skipped']} bad rows; first: "
            + "; ".join(summary["skipped_examples"][:3]),
            file=sys.stderr,
        )
    print(
        f"evaluated {summary['actions']} actions from {summary['rows']} rows "
        f"({summary['skipped']} skipped) in {summary['seconds']:.2f} s "
        f"({summary['rows_per_second']} rows/s) -> {out}"
    )
    return 0
