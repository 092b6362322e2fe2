"""Replay of a recorded sensor log through SGR: ``sgreward evaluate LOG.csv``.

A log is a CSV file with a header row and one row per input: a column per sensor, named
as the config's sensors, an optional action column (a label that stays constant during
an action) and an optional time column (numbers of seconds, or dates and times such as
``2020-03-09 10:14:33`` and ISO 8601 stamps, :func:`~sgreward.replay._csv_text.cell_time`);
other columns are ignored. The delimiter is ``,``, ``;`` or a tab, found from the header
line unless given (``delimiter``). Rows are grouped into
actions either by a fixed count (``inputs_per_action``, Table 2's 100 inputs per action in
the paper) or by runs of equal labels in the action column, and each action is evaluated
by a :class:`~sgreward.RewardGenerator` (Eqs. 1-17) whose state carries over from action to
action, exactly as on the robot::

    from sgreward import RewardGenerator, load_config
    from sgreward.replay import evaluate_log

    generator = RewardGenerator.from_config(load_config("robot.toml"))
    for action in evaluate_log("log.csv", generator, inputs_per_action=100):
        print(action.index, action.first_line, action.reward, action.result.evaluations)

The file is streamed with the :mod:`csv` module: memory stays constant whatever its
length (one action's rows at most, capped by switching to the generator's streaming API
for very long actions). A malformed row (a non-numeric or non-finite cell, an empty cell,
a ragged row) raises :class:`~sgreward.errors.SensorInputError` with a
``LOG.csv:LINE: column 'x': ...`` message, or with ``skip_bad=True`` is skipped and
counted. ``reward`` is the evaluation for learning ``M*`` (Eq. 17 or 14): a log has no
external reward, add ``r_EX`` yourself for Eqs. 30-31.

Warm-up: an action during which a sensor's predictor has not yet been fitted on a full
history (fewer than ``H`` inputs seen, Eq. 5; for the ``"last"`` predictor, none) is
*warming up* for that sensor (:func:`warming_up`, :attr:`ActionRecord.warming_up`): the
sensor's indicators then judge from missing history, and its danger is never counted as
an alarm (:attr:`ActionRecord.alarm`).

This module reads the rows (:class:`LogReplay`); grouping them into actions, evaluating
and recording them is :mod:`sgreward.replay.actions` (:class:`ActionRecord`,
:func:`warming_up`). The command line ``sgreward evaluate`` is
:mod:`sgreward.replay.report`.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Generator, Iterator
from pathlib import Path
from typing import IO, NamedTuple

from sgreward.engines import SGRGenerator
from sgreward.errors import ConfigError, SensorInputError
from sgreward.replay._csv_text import (
    Lines,
    LongLine,
    bad_row_reason,
    cell_number,
    cell_time,
    check_delimiter,
    delimiter_name,
    detect_delimiter,
    other_delimiter,
    parse_stamp,
    undecodable,
)
from sgreward.replay._source import MAX_LINE_CHARS, STDIN, log_name, open_log
from sgreward.replay.actions import CHUNK_ROWS as CHUNK_ROWS
from sgreward.replay.actions import MAX_SKIPPED_EXAMPLES as MAX_SKIPPED_EXAMPLES
from sgreward.replay.actions import ActionReplay, BadRow, Row, SensorNames, check_inputs_per_action

__all__ = ["STDIN", "LogReplay", "evaluate_log", "read_blocks", "read_header"]


class _Columns(NamedTuple):
    """Where a log's columns are (:meth:`LogReplay._read_header`)."""

    header: list[str]
    sensors: list[tuple[int, str]]  # (index, sensor name)
    action: int | None
    time: int | None


class LogReplay(ActionReplay):
    """The actions of a sensor log, evaluated one by one as the file is streamed.

    Build it with :func:`evaluate_log`. Iterating reads the file; the counters below are
    up to date after every action.

    Attributes:
        path: The log file.
        generator: The generator evaluating the actions (its state carries over).
        rows: Data rows read so far (blank lines excluded, bad rows included).
        skipped: Bad rows skipped (``skip_bad=True``).
        skipped_examples: The messages of the first skipped rows.
        actions: Actions yielded so far.
        header: The header's column names, once read.
        delimiter: The delimiter given, or (once the header is read) the one found.
        stamped: Whether the time column holds dates and times (seconds since the epoch
            are reported; the plot counts from the first input).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        generator: SGRGenerator,
        inputs_per_action: int | None = None,
        action_column: str | None = None,
        skip_bad: bool = False,
        time_column: str | None = None,
        chunk_rows: int = CHUNK_ROWS,
        delimiter: str | None = None,
    ):
        if (inputs_per_action is None) == (action_column is None):
            raise ConfigError(
                "evaluate_log: give exactly one of inputs_per_action (a fixed number of rows "
                "per action) or action_column (a column whose value changes between actions)",
                field="inputs_per_action",
            )
        check_inputs_per_action("evaluate_log", inputs_per_action)
        if not isinstance(chunk_rows, int) or chunk_rows < 1:
            raise ConfigError(f"evaluate_log: chunk_rows must be >= 1, got {chunk_rows!r}")
        self.path = Path(log_name(path))
        self._source: str | os.PathLike[str] = path
        self.generator = generator
        self.sensor_names = tuple(generator.sensor_names)
        self.inputs_per_action = inputs_per_action
        self.action_column = action_column
        self.time_column = time_column
        self.skip_bad = bool(skip_bad)
        self.chunk_rows = chunk_rows
        self.rows = 0
        self.skipped = 0
        self.skipped_examples: list[str] = []
        self.actions = 0
        self.header: tuple[str, ...] | None = None
        try:
            self.delimiter = check_delimiter(delimiter)
        except ValueError as exc:
            raise ConfigError(f"evaluate_log: {exc}", field="delimiter") from None
        self.stamped = False
        self._init_warmup()
        self._it = self._run()

    # ------------------------------------------------------------------ reading
    def _column_index(self, header: list[str], name: str, role: str) -> int:
        where = [j for j, h in enumerate(header) if h == name]
        if not where:
            raise SensorInputError(
                f"{self.path}:1: column {name!r}: missing from the header ({role}); "
                f"the header has {header}",
                sensor=name if role.startswith("sensor") else None,
            )
        if len(where) > 1:
            raise SensorInputError(
                f"{self.path}:1: column {name!r}: appears {len(where)} times in the header",
                sensor=name if role.startswith("sensor") else None,
            )
        return where[0]

    def _open(self) -> IO[str]:
        return open_log(self._source)

    def _rows(self) -> Generator[Row, None, None]:
        """Parse the file: ``(values, line, time, label)`` per good row, bad rows handled.

        A row's line is the first physical line of its record (a quoted field may hold
        newlines). A record spanning several lines is taken only if it is a good row;
        otherwise its first line alone is the bad record and the lines after it are read
        again, so an unterminated quote costs one line, never the rest of the file.
        """
        with self._open() as f:
            lines = Lines(f, MAX_LINE_CHARS)  # the bound as it is now
            if self.delimiter is None:
                self.delimiter = detect_delimiter(lines.peek())
            reader = csv.reader(lines, delimiter=self.delimiter, strict=True)
            columns = self._read_header(reader)
            while True:
                lines.start_record()
                line = lines.next_number
                try:
                    row = next(reader)
                except StopIteration:
                    break
                except (csv.Error, LongLine) as exc:
                    bad = BadRow(f"{self.path}:{line}: cannot parse the row: {exc}", None)
                    self.rows += 1
                    self._bad(self._first_line_only(lines, line, bad))
                    continue
                if not row:
                    continue  # a blank line
                self.rows += 1
                try:
                    parsed = self._parse_row(row, line, columns)
                except BadRow as exc:
                    self._bad(self._first_line_only(lines, line, exc))
                    continue
                yield parsed

    def _read_header(self, reader: Iterator[list[str]]) -> _Columns:
        """Read the header row; find the sensors', the action's and the time's columns.

        Raises:
            SensorInputError: If the file is empty, the header unparsable or not UTF-8, or
                a column missing or repeated.
        """
        names = self.sensor_names
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise SensorInputError(
                f"{self.path}:1: the file is empty; expected a header row naming the "
                f"sensor columns {list(names)}"
            ) from None
        except (csv.Error, LongLine) as exc:
            raise SensorInputError(f"{self.path}:1: cannot parse the header: {exc}") from None
        bad_header = undecodable(self.path, self.header, header, 1)
        if bad_header is not None:
            raise SensorInputError(f"{bad_header} in the header") from None
        self.header = tuple(header)
        assert self.delimiter is not None
        other = other_delimiter(header, self.delimiter)
        if other is not None:
            raise SensorInputError(
                f"{self.path}:1: the header is one column {header[0]!r} when split at "
                f"{delimiter_name(self.delimiter)}, and it holds {delimiter_name(other)}: the "
                f"file looks {delimiter_name(other)}-separated; pass --delimiter "
                f"{delimiter_name(other)} (delimiter={other!r}), or leave it out to detect it"
            )
        sensor_idx = [self._column_index(header, n, "sensor of the config") for n in names]
        act_idx = (
            None
            if self.action_column is None
            else self._column_index(header, self.action_column, "the action column")
        )
        time_idx = (
            None
            if self.time_column is None
            else self._column_index(header, self.time_column, "the time column")
        )
        return _Columns(header, list(zip(sensor_idx, names, strict=True)), act_idx, time_idx)

    def _parse_row(self, row: list[str], line: int, columns: _Columns) -> Row:
        """One data row: its sensors' values, time and label.

        Raises:
            BadRow: If a cell is not UTF-8, the row ragged, a value not a finite number
                or the label empty.
        """
        header, time_idx, act_idx = columns.header, columns.time, columns.action
        width = len(header)
        bad = undecodable(self.path, self.header, row, line)
        if bad is not None:
            raise bad
        if len(row) != width:
            if len(row) < width:
                missing = header[len(row)]
                raise BadRow(
                    f"{self.path}:{line}: column {missing!r}: missing (ragged row: "
                    f"{len(row)} fields, the header has {width})",
                    missing,
                )
            raise BadRow(
                f"{self.path}:{line}: ragged row: {len(row)} fields, the header "
                f"has {width} (field {width + 1} has no column)",
                None,
            )
        values = [cell_number(self.path, row, j, n, line) for j, n in columns.sensors]
        t = None
        if time_idx is not None:
            t, stamped = cell_time(self.path, row, time_idx, header[time_idx], line)
            if stamped and not self.stamped:
                self.stamped = self.relative_time = True  # the plot counts from t0
        label = None
        if act_idx is not None:
            label = row[act_idx].strip()
            if not label:
                raise BadRow(
                    f"{self.path}:{line}: column {header[act_idx]!r}: empty action label",
                    header[act_idx],
                )
        return values, line, t, label

    def _first_line_only(self, lines: Lines, line: int, exc: BadRow) -> BadRow:
        """A bad record: if it spans several lines, only its first is bad; reread the rest."""
        last = lines.give_back_all_but_first()
        if last is None:
            return exc
        return BadRow(
            f"{self.path}:{line}: a quoted field opens on this line and the record it starts "
            f"(lines {line}-{last}) is not a valid row ({bad_row_reason(exc, self.path)}); "
            f"only line {line} is taken as bad",
            exc.column,
        )


def read_blocks(
    path: str | os.PathLike[str],
    sensor_names: tuple[str, ...],
    inputs_per_action: int | None = None,
    action_column: str | None = None,
    skip_bad: bool = False,
    time_column: str | None = None,
    delimiter: str | None = None,
) -> LogReplay:
    """A log's actions as raw blocks, read as :func:`evaluate_log` reads them.

    Iterate ``reader.blocks()`` for ``(block, first_line, last_line)``; the counters
    (``rows``, ``skipped``) are those of :class:`LogReplay`. A ``time_column`` is read as
    :func:`evaluate_log` reads it (numbers or dates and times; a bad cell is a bad row).
    """
    names = SensorNames(tuple(sensor_names))
    return LogReplay(
        path, names, inputs_per_action, action_column, skip_bad, time_column,  # type: ignore[arg-type]
        delimiter=delimiter,
    )  # fmt: skip


class Header(NamedTuple):
    """A log's header as :func:`read_header` finds it.

    Attributes:
        names: The column names (stripped).
        delimiter: The delimiter given, or the one found.
        first: The first data row's cells (empty if there is none or it is unreadable).
    """

    names: list[str]
    delimiter: str
    first: list[str]

    def stamp_columns(self) -> list[str]:
        """The columns whose first data cell is a date and time (a time, not a sensor)."""
        return [
            name
            for name, cell in zip(self.names, self.first, strict=False)
            if parse_stamp(cell.strip()) is not None
        ]


def read_header(path: str | os.PathLike[str], delimiter: str | None = None) -> Header:
    """The header (and first data row) of a CSV log, its delimiter found if not given.

    Raises:
        ConfigError: If ``delimiter`` is not a valid delimiter.
        SensorInputError: If the file cannot be read, its header cannot be parsed, or the
            header is one column holding another delimiter (the wrong one was given).
    """
    try:
        given = check_delimiter(delimiter)
    except ValueError as exc:
        raise ConfigError(f"--delimiter: {exc}", field="delimiter") from None
    name = log_name(path)
    with open_log(path) as fh:
        lines = Lines(fh, MAX_LINE_CHARS)
        found = given or detect_delimiter(lines.peek())
        reader = csv.reader(lines, delimiter=found, strict=True)
        try:
            names = [h.strip() for h in next(reader, [])]
            first = next(reader, [])
        except (csv.Error, LongLine) as exc:
            raise SensorInputError(f"{name}:1: cannot parse the header: {exc}") from None
    other = other_delimiter(names, found)
    if other is not None:
        raise SensorInputError(
            f"{name}:1: the header is one column {names[0]!r} when split at "
            f"{delimiter_name(found)}, and it holds {delimiter_name(other)}: pass --delimiter "
            f"{delimiter_name(other)}, or leave it out to detect it"
        )
    return Header(names, found, first)


def evaluate_log(
    path: str | os.PathLike[str],
    generator: SGRGenerator,
    inputs_per_action: int | None = None,
    action_column: str | None = None,
    skip_bad: bool = False,
    time_column: str | None = None,
    delimiter: str | None = None,
) -> LogReplay:
    """Stream a sensor log through a generator, one action at a time.

    Args:
        path: The CSV log: a header row, then one row per input with a column per sensor
            named as ``generator.sensor_names``; other columns are ignored.
        generator: Evaluates the actions; its state carries over between them (and is
            left as after the last action).
        inputs_per_action: Rows per action (the last action may hold fewer).
        action_column: Instead, a column whose value labels the action: a new action
            starts wherever the label changes.
        skip_bad: Skip malformed rows (counted in ``.skipped``) instead of raising.
        time_column: An optional column of times, reported per action: numbers of
            seconds, or dates and times (``2020-03-09 10:14:33``, ISO 8601), read as
            seconds since the epoch (UTC unless the stamp has an offset).
        delimiter: ``","``, ``";"``, a tab (``"tab"``) or another character; ``None``:
            the one of those three that splits the header line into the most fields.

    Returns:
        A :class:`LogReplay`: an iterator of :class:`ActionRecord` in file order, with
        ``rows``, ``skipped`` and ``skipped_examples`` counters.

    Raises:
        ConfigError: If not exactly one of ``inputs_per_action`` and ``action_column`` is
            given, or ``inputs_per_action < 1``.
        SensorInputError: While iterating: the file is unreadable or empty, a column is
            missing from the header, or (without ``skip_bad``) a row is malformed; the
            message starts with ``LOG.csv:LINE: column 'x':``.
    """
    return LogReplay(
        path, generator, inputs_per_action, action_column, skip_bad, time_column,
        delimiter=delimiter,
    )  # fmt: skip
