"""Replay of a recorded sensor log through SGR: ``sgreward evaluate LOG.csv``.

A log is a CSV file with a header row and one row per input: a column per sensor, named
as the config's sensors, an optional action column (a label that stays constant during
an action) and an optional time column; other columns are ignored. Rows are grouped into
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

The command line ``sgreward evaluate`` is :mod:`sgreward.replay.report`.
"""

from __future__ import annotations

import collections
import csv
import math
import os
import re
from collections.abc import Generator, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from sgreward._io import MAX_LINE_CHARS, log_name, open_log
from sgreward._types import FloatArray
from sgreward.core.generator import ActionEvaluation
from sgreward.core.sensor import SensorSpec
from sgreward.engines import SGRGenerator
from sgreward.errors import ConfigError, SensorInputError

__all__ = [
    "ActionRecord",
    "LogReplay",
    "evaluate_log",
    "read_blocks",
    "warming_up",
]


#: Rows of one action held in memory before the replay switches to the streaming API.
CHUNK_ROWS = 10_000
#: A number as a log may hold it: ASCII digits only (``float()`` would also take ``1_0``
#: and other scripts' digits, which a sensor log never means).
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_SPECIAL = re.compile(r"[+-]?(?:nan|inf|infinity)", re.ASCII | re.IGNORECASE)
#: What undecodable bytes become (surrogate escapes), so they can be found in a row.
_ESCAPED = re.compile("[\udc80-\udcff]")
#: Most skipped-row messages kept for the report (the count itself is exact).
MAX_SKIPPED_EXAMPLES = 20


@dataclass(frozen=True)
class ActionRecord:
    """One evaluated action of a log.

    Attributes:
        index: 0-based action number.
        first_line: Line of the file (1-based, the header is line 1) of its first row.
        last_line: Line of its last row.
        n_inputs: Number of inputs (rows) it holds, skipped rows excluded.
        result: The generator's evaluation: ``reward`` (``M*``), ``evaluations``
            (``M_E`` per sensor, Eq. 12) and ``active``.
        label: The action column's value, if grouped by one.
        t_start: The time column's value at the first row, if a time column is used.
        t_end: The time column's value at the last row.
        warming_up: Per sensor, whether it was warming up during the action
            (:func:`warming_up`); empty where the generator does not show its sensors.
    """

    index: int
    first_line: int
    last_line: int
    n_inputs: int
    result: ActionEvaluation
    label: str | None = None
    t_start: float | None = None
    t_end: float | None = None
    warming_up: tuple[bool, ...] = ()

    @property
    def reward(self) -> float:
        """``M*`` of the action (Eq. 17 or 14)."""
        return self.result.reward

    @property
    def warming(self) -> bool:
        """Whether some sensor was warming up during the action."""
        return any(self.warming_up)

    @property
    def alarm(self) -> bool:
        """Whether a sensor that was not warming up indicated danger (``m > 0``, Eq. 11)."""
        warm = self.warming_up or (False,) * len(self.result.active)
        return any(bool(a) and not w for a, w in zip(self.result.active, warm, strict=True))


def warming_up(spec: SensorSpec, seen: int) -> bool:
    """Whether a sensor that has seen ``seen`` inputs warms up during the next action.

    It does until its history holds ``H`` inputs (the predictor's history: Eq. 5's fit on
    fewer is partial, or there is none), or, for the ``"last"`` predictor (no fit), before
    its first input (its threshold has seen no data).
    """
    need = 1 if spec.predictor.kind == "last" else max(spec.predictor.history, 1)
    return seen < need


def _sensor_specs(generator: object) -> list[tuple[SensorSpec, int]] | None:
    """``(spec, inputs in its history)`` per sensor, if the generator shows its sensors."""
    sensors = getattr(generator, "sensors", None)
    if not isinstance(sensors, list):
        return None
    out = []
    for sensor in sensors:
        spec = getattr(sensor, "spec", None)
        if not isinstance(spec, SensorSpec):
            return None
        out.append((spec, len(getattr(sensor, "history", ()))))
    return out


_Row = tuple[list[float], int, float | None, str | None]


class _SensorNames:
    """Stands in for a generator where only the sensor names are needed (:func:`read_blocks`)."""

    def __init__(self, names: tuple[str, ...]):
        self.sensor_names = names


class _BadRow(Exception):
    """A malformed row; carries its ``LOG.csv:LINE: ...`` message and column."""

    def __init__(self, message: str, column: str | None):
        super().__init__(message)
        self.column = column


class _LongLine(Exception):
    """A physical line longer than :data:`~sgreward._io.MAX_LINE_CHARS` (it is skipped)."""

    def __init__(self, line: int):
        super().__init__(f"line {line} is longer than {MAX_LINE_CHARS} characters")
        self.line = line


def _reason(exc: Exception, path: Path) -> str:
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

    def __init__(self, fh: IO[str]):
        self._fh = fh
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
            text = self._fh.readline(MAX_LINE_CHARS + 1)
            if not text:
                raise StopIteration
            self._read += 1
            number = self._read
            if len(text) > MAX_LINE_CHARS and not text.endswith(("\n", "\r")):
                while True:  # skip the rest of the line in bounded pieces
                    rest = self._fh.readline(MAX_LINE_CHARS)
                    if not rest or rest.endswith(("\n", "\r")):
                        break
                text = None
        self._taken.append((number, text))
        if text is None:
            raise _LongLine(number)
        return text


class _Action:
    """The rows of the action being read: a buffer, or an open streaming action."""

    def __init__(self, generator: SGRGenerator, chunk_rows: int):
        self.generator = generator
        self.chunk_rows = chunk_rows
        self.rows: list[list[float]] = []
        self.streaming = False
        self.count = 0
        self.first_line = 0
        self.last_line = 0
        self.label: str | None = None
        self.t_start: float | None = None
        self.t_end: float | None = None

    def add(self, values: list[float], line: int, t: float | None) -> None:
        if self.count == 0:
            self.first_line = line
            self.t_start = t
        self.count += 1
        self.last_line = line
        self.t_end = t
        if self.streaming:
            self.generator.observe(values)
            return
        self.rows.append(values)
        if len(self.rows) >= self.chunk_rows:
            # A very long action: feed it input by input (same numbers, constant memory).
            self.generator.begin_action()
            self.streaming = True
            for row in self.rows:
                self.generator.observe(row)
            self.rows = []

    def finish(self) -> ActionEvaluation:
        if self.streaming:
            return self.generator.end_action()
        return self.generator.evaluate_action(np.array(self.rows, dtype=np.float64))


class LogReplay(Iterator[ActionRecord]):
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
    ):
        if (inputs_per_action is None) == (action_column is None):
            raise ConfigError(
                "evaluate_log: give exactly one of inputs_per_action (a fixed number of rows "
                "per action) or action_column (a column whose value changes between actions)",
                field="inputs_per_action",
            )
        if inputs_per_action is not None and (
            isinstance(inputs_per_action, bool)
            or not isinstance(inputs_per_action, int)
            or inputs_per_action < 1
        ):
            raise ConfigError(
                f"evaluate_log: inputs_per_action must be an integer >= 1, "
                f"got {inputs_per_action!r}",
                field="inputs_per_action",
            )
        if not isinstance(chunk_rows, int) or chunk_rows < 1:
            raise ConfigError(f"evaluate_log: chunk_rows must be >= 1, got {chunk_rows!r}")
        self.path = Path(log_name(path))
        self._source: str | os.PathLike[str] = path
        self.generator = generator
        self.sensor_names: tuple[str, ...] = tuple(generator.sensor_names)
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
        self._init_warmup()
        self._it = self._run()

    def _init_warmup(self) -> None:
        found = _sensor_specs(self.generator)
        self._specs = [] if found is None else [spec for spec, _ in found]
        self._seen = [] if found is None else [n for _, n in found]

    def __iter__(self) -> LogReplay:
        return self

    def __next__(self) -> ActionRecord:
        return next(self._it)

    def close(self) -> None:
        """Stop reading and close the file."""
        self._it.close()

    #: Whether the plot's times count from the first input (a bag's epoch stamps).
    relative_time = False

    def source_summary(self) -> dict[str, Any]:
        """What the source adds to ``summary.json`` (a CSV log: nothing)."""
        return {}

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

    def _number(self, row: list[str], j: int, name: str, line: int) -> float:
        cell = row[j].strip()
        if not _NUMBER.fullmatch(cell):
            if not cell:
                what = "empty cell"
            elif _SPECIAL.fullmatch(cell):
                what = f"{cell!r} is not a finite number"
            else:
                what = f"{cell!r} is not a number (plain decimal digits, '.', 'e' and a sign)"
            raise _BadRow(f"{self.path}:{line}: column {name!r}: {what}", name)
        value = float(cell)
        if not math.isfinite(value):  # e.g. 1e999
            raise _BadRow(
                f"{self.path}:{line}: column {name!r}: {cell!r} is not a finite number", name
            )
        return value

    def _bad(self, exc: _BadRow) -> None:
        if not self.skip_bad:
            raise SensorInputError(
                f"{exc} (pass --skip-bad / skip_bad=True to skip such rows)",
                sensor=exc.column if exc.column in self.generator.sensor_names else None,
            )
        self.skipped += 1
        if len(self.skipped_examples) < MAX_SKIPPED_EXAMPLES:
            self.skipped_examples.append(str(exc))

    def _record(self, action: _Action) -> ActionRecord:
        try:
            result = action.finish()
        except SensorInputError as exc:
            raise SensorInputError(
                f"{self.path}:{action.first_line}-{action.last_line}: {exc}",
                sensor=exc.sensor,
            ) from exc
        warming = tuple(
            warming_up(spec, seen) for spec, seen in zip(self._specs, self._seen, strict=True)
        )
        self._seen = [seen + action.count for seen in self._seen]
        record = ActionRecord(
            index=self.actions,
            first_line=action.first_line,
            last_line=action.last_line,
            n_inputs=action.count,
            result=result,
            label=action.label,
            t_start=action.t_start,
            t_end=action.t_end,
            warming_up=warming,
        )
        self.actions += 1
        return record

    def _open(self) -> IO[str]:
        return open_log(self._source)

    def _undecodable(self, row: list[str], line: int) -> _BadRow | None:
        for j, cell in enumerate(row):
            found = _ESCAPED.search(cell)
            if found:
                byte = ord(found.group()) - 0xDC00
                column = self.header[j] if self.header and j < len(self.header) else None
                where = f"column {column!r}: " if column else f"field {j + 1}: "
                return _BadRow(
                    f"{self.path}:{line}: {where}byte 0x{byte:02x} is not UTF-8 "
                    "(save the log as UTF-8)",
                    column,
                )
        return None

    def _rows(self) -> Generator[_Row, None, None]:
        """Parse the file: ``(values, line, time, label)`` per good row, bad rows handled.

        A row's line is the first physical line of its record (a quoted field may hold
        newlines). A record spanning several lines is taken only if it is a good row;
        otherwise its first line alone is the bad record and the lines after it are read
        again, so an unterminated quote costs one line, never the rest of the file.
        """
        names = self.sensor_names
        with self._open() as f:
            lines = _Lines(f)
            reader = csv.reader(lines, strict=True)
            try:
                header = [h.strip() for h in next(reader)]
            except StopIteration:
                raise SensorInputError(
                    f"{self.path}:1: the file is empty; expected a header row naming the "
                    f"sensor columns {list(names)}"
                ) from None
            except (csv.Error, _LongLine) as exc:
                raise SensorInputError(f"{self.path}:1: cannot parse the header: {exc}") from None
            bad_header = self._undecodable(header, 1)
            if bad_header is not None:
                raise SensorInputError(f"{bad_header} in the header") from None
            self.header = tuple(header)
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
            width = len(header)
            columns = list(zip(sensor_idx, names, strict=True))
            while True:
                lines.start_record()
                line = lines.next_number
                try:
                    row = next(reader)
                except StopIteration:
                    break
                except (csv.Error, _LongLine) as exc:
                    bad = _BadRow(f"{self.path}:{line}: cannot parse the row: {exc}", None)
                    self.rows += 1
                    self._bad(self._first_line_only(lines, line, bad))
                    continue
                if not row:
                    continue  # a blank line
                self.rows += 1
                try:
                    undecodable = self._undecodable(row, line)
                    if undecodable is not None:
                        raise undecodable
                    if len(row) != width:
                        if len(row) < width:
                            missing = header[len(row)]
                            raise _BadRow(
                                f"{self.path}:{line}: column {missing!r}: missing (ragged row: "
                                f"{len(row)} fields, the header has {width})",
                                missing,
                            )
                        raise _BadRow(
                            f"{self.path}:{line}: ragged row: {len(row)} fields, the header "
                            f"has {width} (field {width + 1} has no column)",
                            None,
                        )
                    values = [self._number(row, j, n, line) for j, n in columns]
                    t = (
                        None
                        if time_idx is None
                        else self._number(row, time_idx, header[time_idx], line)
                    )
                    label = None
                    if act_idx is not None:
                        label = row[act_idx].strip()
                        if not label:
                            raise _BadRow(
                                f"{self.path}:{line}: column {header[act_idx]!r}: empty action "
                                "label",
                                header[act_idx],
                            )
                except _BadRow as exc:
                    self._bad(self._first_line_only(lines, line, exc))
                    continue
                yield values, line, t, label

    def _first_line_only(self, lines: _Lines, line: int, exc: _BadRow) -> _BadRow:
        """A bad record: if it spans several lines, only its first is bad; reread the rest."""
        last = lines.give_back_all_but_first()
        if last is None:
            return exc
        return _BadRow(
            f"{self.path}:{line}: a quoted field opens on this line and the record it starts "
            f"(lines {line}-{last}) is not a valid row ({_reason(exc, self.path)}); only line "
            f"{line} is taken as bad",
            exc.column,
        )

    def _actions(self) -> Generator[tuple[str, Any], None, None]:
        """Group the rows into actions: ``("row", row)`` per row, ``("end", None)`` per action."""
        per_action = self.inputs_per_action
        count = 0
        current: str | None = None
        for values, line, t, label in self._rows():
            if self.action_column is not None and count and label != current:
                yield "end", None
                count = 0
            current = label
            yield "row", (values, line, t, label)
            count += 1
            if per_action is not None and count == per_action:
                yield "end", None
                count = 0
        if count:
            yield "end", None

    def _run(self) -> Generator[ActionRecord, None, None]:
        action = _Action(self.generator, self.chunk_rows)
        for kind, item in self._actions():
            if kind == "row":
                values, line, t, label = item
                action.label = label
                action.add(values, line, t)
            else:
                yield self._record(action)
                action = _Action(self.generator, self.chunk_rows)

    def blocks(self) -> Generator[tuple[FloatArray, int, int], None, None]:
        """The log's actions as raw blocks, without evaluating them.

        Yields:
            ``(block (n_inputs, n_sensors), first_line, last_line)`` per action, grouped as
            the replay groups them; bad rows are refused or skipped as for the replay.
        """
        rows: list[list[float]] = []
        first = last = 0
        for kind, item in self._actions():
            if kind == "row":
                values, line, _, _ = item
                if not rows:
                    first = line
                rows.append(values)
                last = line
            else:
                yield np.array(rows, dtype=np.float64), first, last
                rows = []


def read_blocks(
    path: str | os.PathLike[str],
    sensor_names: tuple[str, ...],
    inputs_per_action: int | None = None,
    action_column: str | None = None,
    skip_bad: bool = False,
) -> LogReplay:
    """A log's actions as raw blocks, read as :func:`evaluate_log` reads them.

    Iterate ``reader.blocks()`` for ``(block, first_line, last_line)``; the counters
    (``rows``, ``skipped``) are those of :class:`LogReplay`.
    """
    names = _SensorNames(tuple(sensor_names))
    return LogReplay(path, names, inputs_per_action, action_column, skip_bad)  # type: ignore[arg-type]


def evaluate_log(
    path: str | os.PathLike[str],
    generator: SGRGenerator,
    inputs_per_action: int | None = None,
    action_column: str | None = None,
    skip_bad: bool = False,
    time_column: str | None = None,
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
        time_column: An optional column of numeric times, reported per action.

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
    return LogReplay(path, generator, inputs_per_action, action_column, skip_bad, time_column)
