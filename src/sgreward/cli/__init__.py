"""The ``sgreward`` command line: a thin layer over library functions.

Sub-commands register themselves from their own modules:

* ``sgreward reproduce``: the paper's path-learning experiment (:mod:`sgreward.cli._reproduce`);
* ``sgreward evaluate``: replay of a recorded sensor log (:mod:`sgreward.replay.report`);
* ``sgreward calibrate``: SGR constants from a log of normal operation
  (:mod:`sgreward.cli._calibrate`);
* ``sgreward sweep``: parameter sweeps, locally or on Dask (:mod:`sgreward.cli._sweep`);
* ``sgreward search``: the paper's readings searched on Optuna (:mod:`sgreward.cli._search`);
* ``sgreward compile``: compile the numba kernels into the cache ahead of use
  (:mod:`sgreward.cli._compile`).

Exit status: 0 done; 2 bad input or an unwritable output (a one-line message, no
traceback); 130 interrupted (Ctrl-C, SIGINT); 143 terminated (SIGTERM). Either signal
stops every worker process and leaves no partial result and no temporary file.
"""

from __future__ import annotations

import argparse
import re
import signal
import sys
from collections.abc import Sequence
from types import FrameType
from typing import Any

from sgreward._version import __version__
from sgreward.cli._args import Parser, bounded_int
from sgreward.errors import SGRError, Terminated

__all__ = ["Parser", "bounded_int", "build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    parser = Parser(
        prog="sgreward",
        description=(
            "Self-Generation of Reward (SGR): rewards an agent generates from its own sensors, "
            "with the logarithmic integration of Ono, Kurashige et al. (2023)."
        ),
    )
    parser.add_argument("--version", action="version", version=f"sgreward {__version__}")
    sub: Any = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    from sgreward.cli._calibrate import add_calibrate_parser
    from sgreward.cli._compile import add_compile_parser
    from sgreward.cli._evaluate import add_evaluate_parser
    from sgreward.cli._inspect import add_inspect_parser
    from sgreward.cli._reproduce import add_reproduce_parser
    from sgreward.cli._search import add_search_parser
    from sgreward.cli._sweep import add_sweep_parser

    add_reproduce_parser(sub)
    add_evaluate_parser(sub)
    add_calibrate_parser(sub)
    add_sweep_parser(sub)
    add_search_parser(sub)
    add_compile_parser(sub)
    add_inspect_parser(sub)
    return parser


def _terminate(signum: int, frame: FrameType | None) -> None:
    raise Terminated


def _command(argv: Sequence[str] | None) -> str:
    args = list(sys.argv[1:] if argv is None else argv)
    return next((a for a in args if not a.startswith("-")), "")


def _options(parser: argparse.ArgumentParser, command: str) -> set[str]:
    """The long options of ``sgreward COMMAND``."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) and command in action.choices:
            sub = action.choices[command]
            return {o for a in sub._actions for o in a.option_strings if o.startswith("--")}
    return set()


def _as_typed(message: str, options: set[str]) -> str:
    """``message`` with the Python names of the command's options as a user types them.

    A library error says ``inputs_per_action must be ...``; on the command line that is
    ``--inputs-per-action``. A leading ``function_name: `` of the library is dropped.
    """
    for option in sorted(options, key=len, reverse=True):
        python = option[2:].replace("-", "_")
        if "_" not in python:  # one-word options are also ordinary words of a message
            continue
        message = re.sub(rf"(?<![\w-]){re.escape(python)}(?!\w)", option, message)
    return re.sub(r"^[a-z_]+: (?=--)", "", message)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (see the module docstring)."""
    name = f"sgreward {_command(argv)}".rstrip()
    previous: Any = None
    try:
        previous = signal.signal(signal.SIGTERM, _terminate)
    except ValueError:  # not the main thread (e.g. called from a test runner's thread)
        previous = None
    parser: argparse.ArgumentParser | None = None
    try:
        parser = build_parser()  # inside the try: Ctrl-C during start-up is handled too
        args = parser.parse_args(argv)
        status: int = args.func(args)
    except SGRError as exc:
        options = set() if parser is None else _options(parser, _command(argv))
        text = _as_typed(str(exc), options)
        print(f"{name}: error: {text}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. the disk filled up while results were being written
        where = f": {exc.filename}" if exc.filename else ""
        text = " ".join(str(exc.strerror or exc).split())
        print(f"{name}: error: {text}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{name}: interrupted; no partial results were written", file=sys.stderr)
        return 130
    except Terminated:
        print(f"{name}: terminated; no partial results were written", file=sys.stderr)
        return 143
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
