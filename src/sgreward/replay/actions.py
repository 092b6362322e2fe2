"""The action assembly of a replay: rows grouped into actions, evaluated, recorded.

What a replay of a sensor log or a bag shares, whatever reads its rows
(:mod:`sgreward.replay.log`, a CSV; :mod:`sgreward.replay.bag`, a ROS 2 bag): rows are
grouped into actions by a fixed count (``inputs_per_action``, Table 2's 100 inputs per
action in the paper) or by runs of equal labels (:meth:`ActionReplay._actions`), each
action is evaluated by a :class:`~sgreward.RewardGenerator` (Eqs. 1-17) whose state carries
over from action to action, in one block or, for a very long action, input by input
through the streaming API (:class:`Action`), and recorded as an :class:`ActionRecord`
with the sensors that were warming up (:func:`warming_up`, Eq. 5's history) during it,
and, when asked (``explain``), which indicators of each dangerous sensor fell below 0.5
(:attr:`ActionRecord.why`: Eq. 1's ``E_M``, Eq. 4's ``E_P``, Eq. 7's ``E_T``).
"""

from __future__ import annotations

from collections.abc import Generator, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

import numpy as np

from sgreward._types import FloatArray
from sgreward.core.generator import ActionEvaluation, RewardGenerator
from sgreward.core.sensor import SensorSpec
from sgreward.engines import SGRGenerator
from sgreward.errors import ConfigError, SensorInputError

__all__ = ["ActionRecord", "check_inputs_per_action", "warming_up"]


def check_inputs_per_action(owner: str, inputs_per_action: object) -> None:
    """Refuse an ``inputs_per_action`` that is given but not an integer >= 1.

    Raises:
        ConfigError: ``"<owner>: inputs_per_action must be an integer >= 1, got ..."``.
    """
    if inputs_per_action is not None and (
        isinstance(inputs_per_action, bool)
        or not isinstance(inputs_per_action, int)
        or inputs_per_action < 1
    ):
        raise ConfigError(
            f"{owner}: inputs_per_action must be an integer >= 1, got {inputs_per_action!r}",
            field="inputs_per_action",
        )


#: Rows of one action held in memory before the replay switches to the streaming API.
CHUNK_ROWS = 10_000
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
        why: With ``explain``: per sensor that indicated danger, the indicators that fell
            below 0.5 at some input (``"Temperature: E_M; Current: E_M E_P"``); else "".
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
    why: str = ""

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


def sensor_specs(generator: object) -> list[tuple[SensorSpec, int]] | None:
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


Row = tuple[list[float], int, float | None, str | None]


class SensorNames:
    """Stands in for a generator where only the sensor names are needed (:func:`read_blocks`)."""

    def __init__(self, names: tuple[str, ...]):
        self.sensor_names = names


class BadRow(Exception):
    """A malformed row; carries its ``LOG.csv:LINE: ...`` message and column."""

    def __init__(self, message: str, column: str | None):
        super().__init__(message)
        self.column = column


#: The indicators :attr:`ActionRecord.why` names, with the trace field of each.
_INDICATORS = (("E_M", "e_m"), ("E_P", "e_p"), ("E_T", "e_t"))


def explain(result: ActionEvaluation, names: tuple[str, ...]) -> str:
    """Per sensor active in a traced evaluation, the indicators below 0.5 (Eqs. 1, 4, 7)."""
    trace = result.trace
    if trace is None:
        return ""
    parts = []
    for j, name in enumerate(names):
        if not result.active[j]:
            continue
        fired = [label for label, key in _INDICATORS if (getattr(trace, key)[:, j] < 0.5).any()]
        parts.append(f"{name}: {' '.join(fired)}")
    return "; ".join(parts)


class Action:
    """The rows of the action being read: a buffer, or an open streaming action."""

    def __init__(self, generator: SGRGenerator, chunk_rows: int, trace: bool = False):
        self.generator = generator
        # traces (explain): the fast engine's generator only
        self.traced = generator if trace and isinstance(generator, RewardGenerator) else None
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
        """One more input; past ``chunk_rows``, the action goes on through the streaming API."""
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
            if self.traced is not None:
                self.traced.begin_action(trace=True)
            else:
                self.generator.begin_action()
            self.streaming = True
            for row in self.rows:
                self.generator.observe(row)
            self.rows = []

    def finish(self) -> ActionEvaluation:
        """The action's evaluation (Eqs. 1-17): the buffered block, or the stream's end."""
        if self.streaming:
            return self.generator.end_action()
        block = np.array(self.rows, dtype=np.float64)
        if self.traced is not None:
            return self.traced.evaluate_action(block, trace=True)
        return self.generator.evaluate_action(block)


class ActionReplay(Iterator[ActionRecord]):
    """A replay's actions, evaluated one by one as its rows are read (the shared part).

    A subclass sets the attributes below in its ``__init__`` (then calls
    :meth:`_init_warmup` and sets ``_it = self._run()``) and reads its source in
    :meth:`_rows`; this class groups the rows into actions, evaluates and records them.
    """

    path: Path
    generator: SGRGenerator
    sensor_names: tuple[str, ...]
    inputs_per_action: int | None
    action_column: str | None
    time_column: str | None
    skip_bad: bool
    chunk_rows: int
    rows: int
    skipped: int
    skipped_examples: list[str]
    actions: int
    _it: Generator[ActionRecord, None, None]

    def _init_warmup(self) -> None:
        """Each sensor's spec and inputs already seen, for :func:`warming_up`."""
        found = sensor_specs(self.generator)
        self._specs = [] if found is None else [spec for spec, _ in found]
        self._seen = [] if found is None else [n for _, n in found]

    def __iter__(self) -> Self:
        return self

    def __next__(self) -> ActionRecord:
        return next(self._it)

    def close(self) -> None:
        """Stop reading and close the file."""
        self._it.close()

    #: Whether the plot's times count from the first input (a bag's epoch stamps).
    relative_time = False
    #: Whether each record says which indicators fired (:attr:`ActionRecord.why`; the
    #: fast engine only: per-input traces).
    explain = False

    def source_summary(self) -> dict[str, Any]:
        """What the source adds to ``summary.json`` (a CSV log: nothing)."""
        return {}

    def _bad(self, exc: BadRow) -> None:
        """A bad row: raise (naming it), or with ``skip_bad`` count it and keep its message."""
        if not self.skip_bad:
            raise SensorInputError(
                f"{exc} (pass --skip-bad / skip_bad=True to skip such rows)",
                sensor=exc.column if exc.column in self.generator.sensor_names else None,
            )
        self.skipped += 1
        if len(self.skipped_examples) < MAX_SKIPPED_EXAMPLES:
            self.skipped_examples.append(str(exc))

    def _record(self, action: Action) -> ActionRecord:
        """Evaluate an action's rows (Eqs. 1-17) and record it, with its warm-up flags."""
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
            why=explain(result, self.generator.sensor_names) if self.explain else "",
        )
        self.actions += 1
        return record

    def _rows(self) -> Generator[Row, None, None]:
        """The source's good rows: ``(values, line, time, label)`` (a subclass reads them)."""
        raise NotImplementedError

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
        """The replay: the grouped rows fed to the generator, one record per action."""
        action = Action(self.generator, self.chunk_rows, self.explain)
        for kind, item in self._actions():
            if kind == "row":
                values, line, t, label = item
                action.label = label
                action.add(values, line, t)
            else:
                yield self._record(action)
                action = Action(self.generator, self.chunk_rows, self.explain)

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
