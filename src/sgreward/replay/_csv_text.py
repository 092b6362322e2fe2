"""The text of a CSV sensor log: bounded physical lines, and the cells of a row.

:class:`Lines` hands :mod:`csv` the physical lines of a log, each read with a bounded
``readline`` (a longer line is one bad record, :class:`LongLine`, never read whole), and
gives back the lines of a bad multi-line record so that they are read again;
:func:`cell_number` reads a sensor's or the time's cell (ASCII decimal numbers only, finite)
and :func:`undecodable` finds bytes that are not UTF-8. :func:`cell_time` reads a time cell:
a number of seconds, or a date and time as real logs stamp them (SKAB's ``2020-03-09
10:14:33``, ISO 8601 such as ``2020-03-09T10:14:33.250+01:00``), as seconds since the
epoch (UTC where the stamp has no offset). :func:`detect_delimiter` picks a log's delimiter
(``,``, ``;`` or a tab) from its header line, and :func:`other_delimiter` names the
delimiter a one-column header holds (a file read with the wrong one). The rows themselves
are read by :class:`sgreward.replay.log.LogReplay`.
"""

from __future__ import annotations

import collections
import csv
import datetime
import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from sgreward.replay.actions import BadRow

#: A number as a log may hold it: ASCII digits only (``float()`` would also take ``1_0``
#: and other scripts' digits, which a sensor log never means).
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_DECIMAL_COMMA = re.compile(r"[+-]?\d+,\d+", re.ASCII)
_SPECIAL = re.compile(r"[+-]?(?:nan|inf|infinity)", re.ASCII | re.IGNORECASE)
#: What undecodable bytes become (surrogate escapes), so they can be found in a row.
_ESCAPED = re.compile("[\udc80-\udcff]")
#: The delimiters :func:`detect_delimiter` chooses from, in order of preference on a tie.
DELIMITERS = (",", ";", "\t")
#: What a stamp may look like before :meth:`datetime.datetime.fromisoformat` reads it: a
#: date ``YYYY-MM-DD``, then optionally ``T`` or a space and a time of day.
_STAMP = re.compile(r"\d{4}-\d{2}-\d{2}(?:[T ]\d{2}:\d{2}.*)?", re.ASCII)
_EPOCH = datetime.datetime(1970, 1, 1, tzinfo=datetime.UTC)


class LongLine(Exception):
    """A physical line over the bound (``replay._source.MAX_LINE_CHARS``; skipped)."""

    def __init__(self, line: int, limit: int):
        super().__init__(f"line {line} is longer than {limit} characters")
        self.line = line


def bad_row_reason(exc: Exception, path: Path) -> str:
    """A bad row's message without its ``LOG:LINE: `` prefix (to quote it in another)."""
    text = str(exc)
    prefix = f"{path}:"
    if text.startswith(prefix):  # "LOG:LINE: detail" -> "detail"
        text = text[len(prefix) :].partition(": ")[2] or text
    return text


class Lines(Iterator[str]):
    """The physical lines of a log, numbered, for :mod:`csv`; lines can be given back.

    Lines are read with a bounded ``readline`` (a longer line raises :class:`LongLine`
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

    def _read_line(self) -> tuple[int, str | None] | None:
        """The next physical line from the file (``None`` text: too long); None at its end."""
        text: str | None = self._fh.readline(self._limit + 1)
        if not text:
            return None
        self._read += 1
        if len(text) > self._limit and not text.endswith(("\n", "\r")):
            while True:  # skip the rest of the line in bounded pieces
                rest = self._fh.readline(self._limit)
                if not rest or rest.endswith(("\n", "\r")):
                    break
            text = None
        return self._read, text

    def peek(self) -> str:
        """The next line's text without taking it ("" at the end or for a too long line)."""
        if not self._pending:
            got = self._read_line()
            if got is None:
                return ""
            self._pending.append(got)
        return self._pending[0][1] or ""

    def __next__(self) -> str:
        if self._pending:
            number, text = self._pending.popleft()
        else:
            got = self._read_line()
            if got is None:
                raise StopIteration
            number, text = got
        self._taken.append((number, text))
        if text is None:
            raise LongLine(number, self._limit)
        return text


def cell_number(path: Path, row: list[str], j: int, name: str, line: int) -> float:
    """The number in cell ``j`` of a row (column ``name``, on line ``line``).

    Raises:
        BadRow: If the cell is empty, not a plain decimal number, or not finite.
    """
    cell = row[j].strip()
    if not _NUMBER.fullmatch(cell):
        if not cell:
            what = "empty cell"
        elif _SPECIAL.fullmatch(cell):
            what = f"{cell!r} is not a finite number"
        elif _DECIMAL_COMMA.fullmatch(cell):
            what = f"{cell!r} is not a number: a decimal comma (write {cell.replace(',', '.')!r})"
        else:
            what = f"{cell!r} is not a number (plain decimal digits, '.', 'e' and a sign)"
        raise BadRow(f"{path}:{line}: column {name!r}: {what}", name)
    value = float(cell)
    if not math.isfinite(value):  # e.g. 1e999
        raise BadRow(f"{path}:{line}: column {name!r}: {cell!r} is not a finite number", name)
    return value


def undecodable(
    path: Path, header: tuple[str, ...] | None, row: list[str], line: int
) -> BadRow | None:
    """A row's first byte that is not UTF-8, as a bad row naming its column (or None)."""
    for j, cell in enumerate(row):
        found = _ESCAPED.search(cell)
        if found:
            byte = ord(found.group()) - 0xDC00
            column = header[j] if header and j < len(header) else None
            where = f"column {column!r}: " if column else f"field {j + 1}: "
            return BadRow(
                f"{path}:{line}: {where}byte 0x{byte:02x} is not UTF-8 (save the log as UTF-8)",
                column,
            )
    return None


def detect_delimiter(header_line: str) -> str:
    """The delimiter of :data:`DELIMITERS` that splits a header line into the most fields.

    A tie (a one-column header, say) keeps the earlier one, so ``,`` wins unless another
    delimiter really splits the line.
    """
    best, most = DELIMITERS[0], 0
    for delimiter in DELIMITERS:
        try:
            fields = len(next(csv.reader([header_line], delimiter=delimiter), []))
        except csv.Error:
            continue
        if fields > most:
            best, most = delimiter, fields
    return best


def other_delimiter(header: list[str], delimiter: str) -> str | None:
    """The delimiter a one-column header holds, if it is not ``delimiter`` (else None)."""
    if len(header) != 1:
        return None
    return next((d for d in DELIMITERS if d != delimiter and d in header[0]), None)


def delimiter_name(delimiter: str) -> str:
    """How a delimiter is written on the command line (a backslash and t for a tab)."""
    return "'\\t'" if delimiter == "\t" else repr(delimiter)


def check_delimiter(delimiter: object) -> str | None:
    """A valid delimiter (``"tab"``, or a backslash and t, mean a tab), or None to detect it.

    Raises:
        ValueError: If it is not one character, or a quote, a digit, a letter or a newline.
    """
    if delimiter is None:
        return None
    if delimiter in ("tab", "\\t"):
        return "\t"
    if (
        not isinstance(delimiter, str)
        or len(delimiter) != 1
        or delimiter in '"\r\n.+-'
        or delimiter.isalnum()
    ):
        raise ValueError(
            f"delimiter must be one character such as ',', ';' or 'tab' (not a quote, a "
            f"digit, a letter, a sign, '.' or a newline), got {delimiter!r}"
        )
    return delimiter


def parse_stamp(cell: str) -> float | None:
    """A date and time as seconds since the epoch (UTC if it has no offset), else None."""
    if not _STAMP.fullmatch(cell):
        return None
    try:
        stamp = datetime.datetime.fromisoformat(cell)
    except ValueError:
        return None
    if stamp.tzinfo is None:
        stamp = stamp.replace(tzinfo=datetime.UTC)
    return (stamp - _EPOCH).total_seconds()


def cell_time(path: Path, row: list[str], j: int, name: str, line: int) -> tuple[float, bool]:
    """The time in cell ``j``: a number of seconds, or a date and time (see the module).

    Returns:
        ``(seconds, stamped)``: ``stamped`` is whether the cell was a date and time.

    Raises:
        BadRow: If the cell is empty, neither a number nor a date and time, or not finite.
    """
    cell = row[j].strip()
    if _NUMBER.fullmatch(cell) or not cell or _SPECIAL.fullmatch(cell):
        return cell_number(path, row, j, name, line), False
    seconds = parse_stamp(cell)
    if seconds is None:
        raise BadRow(
            f"{path}:{line}: column {name!r}: {cell!r} is not a number of seconds nor a date "
            "and time (such as 2020-03-09 10:14:33 or ISO 8601 2020-03-09T10:14:33.5+01:00)",
            name,
        )
    return seconds, True
