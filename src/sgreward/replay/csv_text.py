"""The text of a CSV sensor log: bounded physical lines, and the cells of a row.

:class:`_Lines` hands :mod:`csv` the physical lines of a log, each read with a bounded
``readline`` (a longer line is one bad record, :class:`_LongLine`, never read whole), and
gives back the lines of a bad multi-line record so that they are read again;
:func:`cell_number` reads a sensor's or the time's cell (ASCII decimal numbers only, finite)
and :func:`undecodable` finds bytes that are not UTF-8. The rows themselves are read by
:class:`sgreward.replay.log.LogReplay`.
"""

from __future__ import annotations

import collections
import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from sgreward.replay.actions import _BadRow

#: A number as a log may hold it: ASCII digits only (``float()`` would also take ``1_0``
#: and other scripts' digits, which a sensor log never means).
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_SPECIAL = re.compile(r"[+-]?(?:nan|inf|infinity)", re.ASCII | re.IGNORECASE)
#: What undecodable bytes become (surrogate escapes), so they can be found in a row.
_ESCAPED = re.compile("[\udc80-\udcff]")


class _LongLine(Exception):
    """A physical line longer than the bound (:data:`~sgreward._io.MAX_LINE_CHARS`; skipped)."""

    def __init__(self, line: int, limit: int):
        super().__init__(f"line {line} is longer than {limit} characters")
        self.line = line


def _reason(exc: Exception, path: Path) -> str:
    """A bad row's message without its ``LOG:LINE: `` prefix (to quote it in another)."""
    text = str(exc)
    prefix = f"{path}:"
    if text.startswith(prefix):  # "LOG:LINE: detail" -> "detail"
        text = text[len(prefix) :].partition(": ")[2] or text
    return text


class _Lines(Iterator[str]):
    """The physical lines of a log, numbered, for :mod:`csv`; lines can be given back.

    Lines are read with a bounded ``readline`` (a longer line raises :class:`_LongLine`
    once its rest has been read past), and the lines of the record being parsed are kept
    so that, when the record is bad, all but its first can be read again.
    """

    def __init__(self, fh: IO[str], limit: int):
        self._fh = fh
        self._limit = limit  # characters per physical line
        self._read = 0  # physical lines read from the file
        self._pending: collections.deque[tuple[int, str | None]] = collections.deque()
        self._taken: list[tuple[int, str | None]] = []

    @property
    def next_number(self) -> int:
        """The number of the next line handed out (1-based)."""
        return self._pending[0][0] if self._pending else self._read + 1

    def start_record(self) -> None:
        self._taken = []

    def give_back_all_but_first(self) -> int | None:
        """Return the current record's lines after its first; the last line's number."""
        if len(self._taken) <= 1:
            return None
        last = self._taken[-1][0]
        self._pending.extendleft(reversed(self._taken[1:]))
        self._taken = self._taken[:1]
        return last

    def __next__(self) -> str:
        if self._pending:
            number, text = self._pending.popleft()
        else:
            text = self._fh.readline(self._limit + 1)
            if not text:
                raise StopIteration
            self._read += 1
            number = self._read
            if len(text) > self._limit and not text.endswith(("\n", "\r")):
                while True:  # skip the rest of the line in bounded pieces
                    rest = self._fh.readline(self._limit)
                    if not rest or rest.endswith(("\n", "\r")):
                        break
                text = None
        self._taken.append((number, text))
        if text is None:
            raise _LongLine(number, self._limit)
        return text


def cell_number(path: Path, row: list[str], j: int, name: str, line: int) -> float:
    """The number in cell ``j`` of a row (column ``name``, on line ``line``).

    Raises:
        _BadRow: If the cell is empty, not a plain decimal number, or not finite.
    """
    cell = row[j].strip()
    if not _NUMBER.fullmatch(cell):
        if not cell:
            what = "empty cell"
        elif _SPECIAL.fullmatch(cell):
            what = f"{cell!r} is not a finite number"
        else:
            what = f"{cell!r} is not a number (plain decimal digits, '.', 'e' and a sign)"
        raise _BadRow(f"{path}:{line}: column {name!r}: {what}", name)
    value = float(cell)
    if not math.isfinite(value):  # e.g. 1e999
        raise _BadRow(f"{path}:{line}: column {name!r}: {cell!r} is not a finite number", name)
    return value


def undecodable(
    path: Path, header: tuple[str, ...] | None, row: list[str], line: int
) -> _BadRow | None:
    """A row's first byte that is not UTF-8, as a bad row naming its column (or None)."""
    for j, cell in enumerate(row):
        found = _ESCAPED.search(cell)
        if found:
            byte = ord(found.group()) - 0xDC00
            column = header[j] if header and j < len(header) else None
            where = f"column {column!r}: " if column else f"field {j + 1}: "
            return _BadRow(
                f"{path}:{line}: {where}byte 0x{byte:02x} is not UTF-8 (save the log as UTF-8)",
                column,
            )
    return None
