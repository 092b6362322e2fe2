"""The command line's argument parser and types, shared by the sub-command modules."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import NoReturn

__all__ = ["Parser", "bounded_int"]


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are two lines: the error, and where the help is."""

    def error(self, message: str) -> NoReturn:
        """Print ``PROG: error: MESSAGE`` and a pointer to ``--help``; exit with status 2."""
        message = " ".join(message.split())
        self.exit(2, f"{self.prog}: error: {message}\n(see '{self.prog} --help')\n")


def bounded_int(low: int, high: int, why: str) -> Callable[[str], int]:
    """An ``argparse`` type: an integer in ``[low, high]``, else a one-line error saying why."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be in [{low}, {high}] ({why}), got {value}")
        return value

    parse.__name__ = "integer"
    return parse
