"""The reward generator: sensors -> sensor evaluations -> integration -> reward.

:class:`RewardGenerator` runs SGR for a set of sensors. A robot calls the streaming API,
one reading per sensor at a time::

    gen.begin_action()
    for reading in readings:        # shape (n_sensors,)
        gen.observe(reading)
    result = gen.end_action()       # ActionEvaluation

and a simulator or a log replay calls the batch API on a whole action's inputs::

    result = gen.evaluate_action(block)   # block: shape (n_inputs, n_sensors)

Both run the same array code (:meth:`~sgreward.core.sensor.SensorState.evaluate`), so they
give identical numbers. ``result.reward`` is the evaluation for learning ``M*`` (Eq. 17
or Eq. 14); add the external reward ``r_EX`` yourself (Eqs. 30-31) or let
:class:`sgreward.gym.reward.SGRReward` do it.

Malformed input raises :class:`~sgreward.errors.SensorInputError` before any state is
touched: every sensor is validated and evaluated first, and only then committed.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sgreward._types import FloatArray, IntArray
from sgreward._validation import ReadingRules, check_number, config_error
from sgreward.core.indicators import NEUTRAL_EVALUATION
from sgreward.core.integration import Integration, LogarithmicIntegration
from sgreward.core.sensor import TRACE_FIELDS, SensorBlock, SensorSpec, SensorState
from sgreward.errors import ActionStateError

if TYPE_CHECKING:
    from sgreward.config import SGRConfig

__all__ = ["DEFAULT_GAMMA_E", "ActionEvaluation", "ActionTrace", "RewardGenerator"]


#: Default discount rate of Eq. 12; see the README ("Reconstruction choices").
DEFAULT_GAMMA_E = 0.02

SensorReadings = ArrayLike | Mapping[str, ArrayLike]


@dataclass(frozen=True)
class ActionTrace:
    """Per-input traces of one action; every array has shape ``(n_inputs, n_sensors)``.

    Attributes:
        mu: Running mean of the action's inputs (Eq. 2), sensor units.
        threshold: Threshold used by Eq. 1 at each input (Eq. 3), sensor units.
        prediction: Predicted input (Eq. 6), sensor units; NaN where none was made.
        e_m: Magnitude indicator (Eq. 1).
        e_p: Predictability indicator (Eq. 4).
        e_t: No-input indicator (Eq. 7).
        e: Sensor evaluation of each input (Eq. 9).
        m: Number of indicators below 0.5 (Eq. 11), integers.
        m_e: Running multi-input evaluation ``M_E`` (Eq. 12).
    """

    mu: FloatArray
    threshold: FloatArray
    prediction: FloatArray
    e_m: FloatArray
    e_p: FloatArray
    e_t: FloatArray
    e: FloatArray
    m: NDArray[np.int64]
    m_e: FloatArray

    @classmethod
    def from_blocks(cls, blocks: Sequence[Sequence[SensorBlock]]) -> ActionTrace:
        """Stack per-sensor traces: ``blocks[k][i]`` is sensor ``i`` in chunk ``k``."""
        chunks = []
        for chunk in blocks:
            traces = [b.trace for b in chunk]
            if any(t is None for t in traces):
                raise ValueError("ActionTrace.from_blocks needs blocks evaluated with trace=True")
            chunks.append(np.stack([t for t in traces if t is not None], axis=-1))
        rows = np.concatenate(chunks, axis=1)  # (9, n_inputs, n_sensors)
        fields = dict(zip(TRACE_FIELDS, rows, strict=True))
        m = fields.pop("m").astype(np.int64)
        return cls(m=m, **fields)


@dataclass(frozen=True)
class ActionEvaluation:
    """The self-generated evaluation of one action.

    Attributes:
        reward: The evaluation for learning ``M*`` (Eq. 17 or Eq. 14); 0.0 when no sensor
            indicated danger. Add ``r_EX`` for the paper's reward (Eqs. 30-31).
        evaluations: ``M_E`` per sensor (Eq. 12), shape ``(n_sensors,)``, in ``[0, 1]``.
        active: Whether each sensor indicated danger at some input, shape ``(n_sensors,)``.
        sensor_names: Names of the sensors, in column order.
        n_inputs: Number of inputs per sensor in the action.
        clipped: Inputs of each sensor outside its ``[min, max]`` that were clipped to it,
            shape ``(n_sensors,)``.
        trace: Per-input traces, when requested.
    """

    reward: float
    evaluations: FloatArray
    active: NDArray[np.bool_]
    sensor_names: tuple[str, ...]
    n_inputs: int
    clipped: IntArray
    trace: ActionTrace | None = None

    def as_dict(self) -> dict[str, float]:
        """``{sensor name: M_E}``."""
        return {n: float(v) for n, v in zip(self.sensor_names, self.evaluations, strict=True)}


class RewardGenerator:
    """Self-Generation of Reward for a set of sensors (sections 2-3 of the paper).

    Args:
        sensors: One spec per sensor, in the column order of the inputs; names unique.
        integration: How sensor evaluations become one evaluation: the proposed
            :class:`~sgreward.core.integration.LogarithmicIntegration` (default) or the prior
            :class:`~sgreward.core.integration.WeightedAverageIntegration`.
        gamma_e: Discount rate of Eq. 12, in (0, 1].

    Raises:
        ConfigError: If the sensors are empty or their names repeat, or gamma_e is invalid.
    """

    def __init__(
        self,
        sensors: Sequence[SensorSpec],
        integration: Integration | None = None,
        gamma_e: float = DEFAULT_GAMMA_E,
    ):
        specs = tuple(sensors)
        if not specs:
            raise config_error("RewardGenerator", "sensors", "at least one sensor is needed")
        names = [s.name for s in specs]
        duplicated = sorted({n for n in names if names.count(n) > 1})
        if duplicated:
            raise config_error(
                "RewardGenerator", "sensors", f"sensor names must be unique, repeated: {duplicated}"
            )
        self.gamma_e = check_number("RewardGenerator", "gamma_e", gamma_e, gt=0, le=1)
        self.integration: Integration = integration or LogarithmicIntegration()
        self.specs = specs
        self.sensor_names = tuple(names)
        self.sensors = [SensorState(s) for s in specs]
        self._rules = ReadingRules.from_specs(specs)
        self._in_action = False
        self._carry: list[tuple[float, int, float, bool]] = []
        self._clipped: IntArray = np.zeros(len(specs), dtype=np.int64)
        self._chunks: list[list[SensorBlock]] | None = None

    @classmethod
    def from_config(cls, config: SGRConfig, integration: str | None = None) -> RewardGenerator:
        """Build a generator from a validated config.

        Args:
            config: From :func:`sgreward.load_config` or :func:`sgreward.paper_config`.
            integration: ``"logarithmic"`` or ``"weighted_average"`` to override the
                config's choice (the paper compares both on the same sensors).
        """
        return cls(config.sensors, config.integration_method(integration), config.gamma_e)

    @property
    def n_sensors(self) -> int:
        """Number of sensors."""
        return len(self.sensors)

    @property
    def in_action(self) -> bool:
        """Whether a streaming action is open (between begin_action and end_action)."""
        return self._in_action

    # ------------------------------------------------------------------ evaluation
    def _evaluate(self, block: FloatArray, trace: bool) -> list[SensorBlock]:
        """Evaluate every sensor on ``block`` and commit; nothing changes if any fails."""
        columns = np.ascontiguousarray(block.T)
        results = [
            sensor.evaluate(columns[i], *self._carry[i][:3], self.gamma_e, trace)
            for i, sensor in enumerate(self.sensors)
        ]
        for i, (sensor, res) in enumerate(zip(self.sensors, results, strict=True)):
            sensor.commit(res)
            self._carry[i] = (res.total, res.count, res.m_e, self._carry[i][3] or res.active)
        return results

    def _result(self, n_inputs: int, trace: ActionTrace | None) -> ActionEvaluation:
        evaluations = np.array([c[2] for c in self._carry])
        active = np.array([c[3] for c in self._carry], dtype=bool)
        reward = float(self.integration(evaluations, active))
        return ActionEvaluation(
            reward, evaluations, active, self.sensor_names, n_inputs, self._clipped.copy(), trace
        )

    def begin_action(self, trace: bool = False) -> None:
        """Start an action: refit the predictors and reset ``M_E`` to 0.5 (Eq. 12).

        Args:
            trace: Keep per-input traces for :meth:`end_action` to return.

        Raises:
            ActionStateError: If an action is already open.
        """
        if self._in_action:
            raise ActionStateError("begin_action() called twice; call end_action() first")
        for sensor in self.sensors:
            sensor.begin_action()
        self._carry = [(0.0, 0, NEUTRAL_EVALUATION, False)] * self.n_sensors
        self._clipped = np.zeros(self.n_sensors, dtype=np.int64)
        self._chunks = [] if trace else None
        self._in_action = True

    def observe(self, readings: SensorReadings) -> None:
        """Feed one input per sensor into the open action.

        Args:
            readings: Shape ``(n_sensors,)`` in sensor order, or ``{name: value}``.

        Raises:
            ActionStateError: If no action is open.
            SensorInputError: On a NaN, inf, wrong shape or unknown sensor; the generator
                is left exactly as it was.
        """
        if not self._in_action:
            raise ActionStateError("observe() called outside an action; call begin_action() first")
        block, clipped = self._rules.check(readings, single=True)
        blocks = self._evaluate(block, self._chunks is not None)
        self._clipped += clipped
        if self._chunks is not None:
            self._chunks.append(blocks)

    def end_action(self) -> ActionEvaluation:
        """Close the action and integrate its sensor evaluations (Eqs. 13-17).

        Raises:
            ActionStateError: If no action is open, or no input was observed in it (the
                action then stays open: observe at least one reading, then end it).
        """
        if not self._in_action:
            raise ActionStateError(
                "end_action() called outside an action; call begin_action() first"
            )
        n_inputs = self._carry[0][1]
        if n_inputs == 0:
            raise ActionStateError(
                "end_action() called before any observe(); an action needs at least one "
                "input (the action stays open)"
            )
        trace = ActionTrace.from_blocks(self._chunks) if self._chunks else None
        result = self._result(n_inputs, trace)
        self._in_action = False
        self._chunks = None
        return result

    def check_block(self, block: SensorReadings) -> FloatArray:
        """Validate one action's inputs without changing anything.

        Args:
            block: Shape ``(n_inputs, n_sensors)``, or ``{name: (n_inputs,)}``.

        Returns:
            The block as float64, shape ``(n_inputs, n_sensors)`` in sensor order, clipped
            to the sensors' ranges (:class:`sgreward._validation.ReadingRules`).

        Raises:
            SensorInputError: On input the generator refuses (see ``ReadingRules``).
        """
        return self._rules.check(block, single=False)[0]

    def evaluate_action(self, block: SensorReadings, trace: bool = False) -> ActionEvaluation:
        """Evaluate one whole action's inputs at once (batch API).

        Equivalent to ``begin_action()``, one ``observe`` per row, ``end_action()``.

        Args:
            block: Shape ``(n_inputs, n_sensors)``, sensor units, or ``{name: (n_inputs,)}``.
            trace: Return per-input traces in ``result.trace``.

        Raises:
            ActionStateError: If a streaming action is open.
            SensorInputError: On malformed input; the generator is left exactly as it was.
        """
        if self._in_action:
            raise ActionStateError(
                "evaluate_action() called inside a streaming action; call end_action() first"
            )
        data, clipped = self._rules.check(block, single=False)
        self.begin_action()
        try:
            blocks = self._evaluate(data, trace)
        finally:
            self._in_action = False
        self._clipped = clipped
        return self._result(data.shape[0], ActionTrace.from_blocks([blocks]) if trace else None)

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget everything learned: thresholds, counters, histories, predictors."""
        self.sensors = [SensorState(s) for s in self.specs]
        self._in_action = False
        self._carry = []
        self._clipped = np.zeros(self.n_sensors, dtype=np.int64)
        self._chunks = None

    def copy(self) -> RewardGenerator:
        """An independent deep copy (e.g. to probe evaluations without changing learning)."""
        return copy.deepcopy(self)

    def state_dict(self) -> dict[str, dict[str, object]]:
        """A copy of every sensor's learned state, keyed by sensor name."""
        return {s.spec.name: s.state_dict() for s in self.sensors}

    def __repr__(self) -> str:
        return (
            f"RewardGenerator(sensors={list(self.sensor_names)}, "
            f"integration={self.integration!r}, gamma_e={self.gamma_e})"
        )
