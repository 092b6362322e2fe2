"""Opening a sensor log: a regular file, or standard input, and nothing that reads forever.

Every CSV reader opens its log through :func:`open_log`: regular files only, or ``-`` for
standard input (at most :data:`MAX_STDIN_BYTES`), so that a device (``/dev/zero``), a FIFO
or a directory is refused at once instead of read forever. Bytes that are not UTF-8
decode to surrogate escapes, so that each is reported (or skipped) on its own line.
"""

from __future__ import annotations

import io
import os
import sys
from typing import IO, Any

from sgreward._io import refuse_irregular
from sgreward.errors import SensorInputError

__all__ = ["MAX_LINE_CHARS", "MAX_STDIN_BYTES", "STDIN", "log_name", "open_log"]

#: The log name that means standard input.
STDIN = "-"
#: Most bytes read from standard input (a regular file has no bound: it ends).
MAX_STDIN_BYTES = 1 << 30
#: Longest line of a log, in characters (a longer one is a bad record of its own).
MAX_LINE_CHARS = 1 << 20


def log_name(path: str | os.PathLike[str]) -> str:
    """How messages name a log: its path, or ``<stdin>`` for ``-``."""
    return "<stdin>" if os.fspath(path) == STDIN else os.fspath(path)


class _BoundedReader(io.RawIOBase):
    """A binary stream that refuses to read more than ``limit`` bytes."""

    def __init__(self, raw: IO[bytes], limit: int, name: str):
        self._raw = raw
        self._left = limit
        self._limit = limit
        self._name = name

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        view = memoryview(buffer).cast("B")
        data = self._raw.read(min(len(view), self._left + 1))
        if len(data) > self._left:
            raise SensorInputError(
                f"{self._name}: more than {self._limit} bytes on standard input; pass the "
                "log as a file instead"
            )
        self._left -= len(data)
        view[: len(data)] = data
        return len(data)


def open_log(path: str | os.PathLike[str], stdin_limit: int = MAX_STDIN_BYTES) -> IO[str]:
    """Open a CSV sensor log for reading (UTF-8, a BOM skipped).

    Only a regular file is read, or standard input for ``-`` (at most ``stdin_limit``
    bytes): a device (``/dev/zero``), a FIFO or a directory is refused at once, so no log
    is read forever.

    Raises:
        SensorInputError: If the file cannot be opened or is not a regular file, naming it.
    """
    # Bytes that are not UTF-8 decode to surrogate escapes instead of failing a whole
    # decode chunk, so each is reported (or skipped) on its own line (LogReplay._undecodable).
    if os.fspath(path) == STDIN:
        raw = io.BufferedReader(_BoundedReader(sys.stdin.buffer, stdin_limit, "<stdin>"))
        return io.TextIOWrapper(raw, encoding="utf-8-sig", errors="surrogateescape", newline="")
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)  # non-blocking: opening a FIFO must not wait for a writer
    except OSError as exc:
        raise SensorInputError(f"{path}: cannot read the log: {exc.strerror}") from None
    try:
        refuse_irregular(path, os.fstat(fd), "give a log file, or '-' to read standard input")
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return open(fd, newline="", encoding="utf-8-sig", errors="surrogateescape")
    except BaseException:
        os.close(fd)
        raise
