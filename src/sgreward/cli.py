"""The ``sgreward`` command line: a thin layer over library functions.

Sub-commands register themselves from their own modules:

* ``sgreward reproduce``: the paper's path-learning experiment (:mod:`sgreward.experiment.cli`);
* ``sgreward evaluate``: replay of a recorded sensor log (:mod:`sgreward.replay_cli`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from sgreward import __version__
from sgreward.errors import SGRError

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    parser = argparse.ArgumentParser(
        prog="sgreward",
        description=(
            "Self-Generation of Reward (SGR): rewards an agent generates from its own sensors, "
            "with the logarithmic integration of Ono, Kurashige et al. (2023)."
        ),
    )
    parser.add_argument("--version", action="version", version=f"sgreward {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    from sgreward.experiment.cli import add_reproduce_parser
    from sgreward.replay_cli import add_evaluate_parser

    add_reproduce_parser(sub)
    add_evaluate_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input, 130 interrupted)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status: int = args.func(args)
    except SGRError as exc:
        print(f"sgreward {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"sgreward {args.command}: interrupted; no partial results were written",
            file=sys.stderr,
        )
        return 130
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
