"""The reward generator: sensors -> sensor evaluations -> integration -> reward.

:class:`RewardGenerator` runs SGR for a set of sensors. A robot calls the streaming API,
one reading per sensor at a time::

    gen.begin_action()
    for reading in readings:        # shape (n_sensors,)
        gen.observe(reading)
    result = gen.end_action()       # ActionEvaluation

and a simulator or a log replay calls the batch API on a whole action's inputs::

    result = gen.evaluate_action(block)   # block: shape (n_inputs, n_sensors)

Both run the same compiled step (:mod:`sgreward.core.action`) on the same state, so they
give identical numbers. ``result.reward`` is the evaluation for learning ``M*`` (Eq. 17 or
Eq. 14); add ``r_EX`` yourself (Eqs. 30-31) or let :class:`sgreward.gym.SGRReward` do it.
Malformed input raises :class:`~sgreward.errors.SensorInputError` and changes nothing.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from sgreward._io import write_atomic
from sgreward._jit import Bound
from sgreward._types import FloatArray, IntArray
from sgreward._validation import (
    check_number,
    check_sensor_names,
    check_threshold_reading,
    check_work,
    config_error,
)
from sgreward.core._config import GeneratorConfig
from sgreward.core._savefile import META, SavedFile, Settings, encode
from sgreward.core.action import begin_packed, evaluate_packed, observe_packed
from sgreward.core.evaluation import ActionEvaluation, ActionTrace, SensorState, learned_state
from sgreward.core.inputs import ReadingRules
from sgreward.core.integration import Integration, LogarithmicIntegration
from sgreward.core.packed import PackedState, pack, views
from sgreward.core.predictors import KindSwitches
from sgreward.core.sensor import TRACE_FIELDS, SensorSpec
from sgreward.core.state import (
    DELTA_SCOPES,
    DELTA_UPDATES,
    GeneratorState,
    begin_episode,
    empty_trace,
    new_state,
    switches,
    with_capacity,
)
from sgreward.errors import ActionStateError, ConfigError

__all__ = [
    "DEFAULT_GAMMA_E",
    "ActionEvaluation",
    "ActionTrace",
    "RewardGenerator",
    "SensorState",
]

#: Default discount rate of Eq. 12; see the README ("Reconstruction choices").
DEFAULT_GAMMA_E = 0.02

SensorReadings = ArrayLike | Mapping[str, ArrayLike]


class RewardGenerator:
    """Self-Generation of Reward for a set of sensors (sections 2-3 of the paper).

    Args:
        sensors: One spec per sensor, in the column order of the inputs; names unique.
        integration: How sensor evaluations become one evaluation: the proposed
            :class:`~sgreward.core.integration.LogarithmicIntegration` (default) or the
            prior :class:`~sgreward.core.integration.WeightedAverageIntegration`.
        gamma_e: Discount rate of Eq. 12, in (0, 1].
        delta_update: When Eq. 3 updates the thresholds, one of
            :data:`~sgreward.core.state.DELTA_UPDATES` (default ``"input"``: at every input).
        delta_scope: When the thresholds restart from ``delta0``, one of
            :data:`~sgreward.core.state.DELTA_SCOPES` (default ``"run"``: never;
            ``"episode"``: at :meth:`begin_episode`; ``"action"``: at every action).

    Raises:
        ConfigError: If the sensors are empty or their names repeat, or gamma_e, delta_update
            or delta_scope is invalid.
    """

    def __init__(
        self,
        sensors: Sequence[SensorSpec],
        integration: Integration | None = None,
        gamma_e: float = DEFAULT_GAMMA_E,
        delta_update: str = "input",
        delta_scope: str = "run",
    ):
        specs = tuple(sensors)
        if not specs:
            raise config_error("RewardGenerator", "sensors", "at least one sensor is needed")
        names = check_sensor_names("RewardGenerator", [s.name for s in specs])
        self.gamma_e = check_number("RewardGenerator", "gamma_e", gamma_e, gt=0, le=1)
        self.delta_update, self.delta_scope = check_threshold_reading(
            "RewardGenerator", delta_update, delta_scope, DELTA_UPDATES, DELTA_SCOPES
        )
        check_work("RewardGenerator", specs)
        self.integration = integration or LogarithmicIntegration()
        self.specs = specs
        self.sensor_names = tuple(names)
        self._rules = ReadingRules.from_specs(specs)
        self._rule_table = self._rules.table()
        self._no_trace = empty_trace(len(specs))
        self._reach = max(s.predictor.window for s in specs)  # scratch beyond the inputs
        self._set_state(self._new_state())
        self._switches = switches(self._state)  # what the kernels compile (the kinds in use)
        self._bind()
        self._in_action = False
        self._clipped: IntArray = np.zeros(len(specs), dtype=np.int64)
        self._traces: list[FloatArray] | None = None
        self._last_reward: float | None = None
        self._observed, self._n_observed = 0.0, 0  # the open action's M* so far, its inputs
        self._begin_due = False  # the open action's begin_action, deferred to its first input

    @classmethod
    def from_config(
        cls, config: GeneratorConfig, integration: str | None = None
    ) -> RewardGenerator:
        """Build a generator from a validated config.

        Args:
            config: From :func:`sgreward.load_config` or :func:`sgreward.paper_config`.
            integration: ``"logarithmic"`` or ``"weighted_average"`` to override the
                config's choice (the paper compares both on the same sensors).
        """
        return cls(
            config.sensors,
            config.integration_method(integration),
            config.gamma_e,
            config.delta_update,
            config.delta_scope,
        )

    @property
    def integration(self) -> Integration:
        """How sensor evaluations become one (Eqs. 13-17); may be replaced."""
        return self._integration

    @integration.setter
    def integration(self, method: Integration) -> None:
        self._integration = method
        kernel = getattr(method, "kernel_params", None)  # the methods with a compiled kernel
        self._method: int
        self._params: FloatArray
        self._method, self._params = kernel() if callable(kernel) else (-1, np.zeros(4))

    def _set_state(self, state: GeneratorState) -> None:
        """Keep ``state`` packed: its arrays become views of the buffers the kernels take."""
        self._state, self._packed = pack(state)

    def _bind(self) -> None:
        """The kernels this generator calls, bound to its argument types (:class:`Bound`)."""
        kernels = (evaluate_packed, observe_packed, begin_packed)
        self._evaluate, self._observe, self._begin = (Bound(k) for k in kernels)

    def __getstate__(self) -> dict[str, object]:
        """Pickle and deepcopy without the buffers (views would come back as copies)."""
        unpicklable = ("_packed", "_evaluate", "_observe", "_begin")
        return {k: v for k, v in self.__dict__.items() if k not in unpicklable}

    def __setstate__(self, data: dict[str, object]) -> None:
        self.__dict__.update(data)
        self._set_state(self._state)
        self._bind()

    def _new_state(self) -> GeneratorState:
        return new_state(
            self.specs, self.gamma_e, delta_update=self.delta_update, delta_scope=self.delta_scope
        )

    @property
    def n_sensors(self) -> int:
        """Number of sensors."""
        return len(self.specs)

    @property
    def in_action(self) -> bool:
        """Whether a streaming action is open (between begin_action and end_action)."""
        return self._in_action

    @property
    def state(self) -> GeneratorState:
        """The learned state in arrays (:class:`sgreward.core.state.GeneratorState`)."""
        self._settle()
        return self._state

    @property
    def packed(self) -> PackedState:
        """The buffers the compiled kernels take (:mod:`sgreward.core.packed`)."""
        if self._begin_due:  # tested here: a vector step reads every generator's
            self._settle()
        return self._packed

    def kernel_constants(self) -> tuple[FloatArray, int, FloatArray, KindSwitches, int]:
        """A step's other inputs: rules table, integration code, its constants, switches, reach."""
        return self._rule_table, self._method, self._params, self._switches, self._reach

    def adopt_packed(self, packed: PackedState) -> None:
        """Run on ``packed``, buffers holding this state's values (a stack's slices)."""
        self._settle()
        self._state, self._packed = views(self._state, packed), packed

    @property
    def sensors(self) -> list[SensorState]:
        """A view of each sensor's learned state, in column order."""
        self._settle()
        return [SensorState(self._state, i, s) for i, s in enumerate(self.specs)]

    def prepare(self, n_inputs: int) -> None:
        """Make room for blocks of ``n_inputs`` inputs in the state's work space.

        The batch and streaming APIs do this themselves; call it before driving
        :attr:`state` with the compiled step directly (as the experiment loop does).
        """
        if n_inputs + self._reach > self._state.scratch.shape[1]:  # else: room enough
            self._state = with_capacity(self._state, n_inputs)

    # ------------------------------------------------------------------ evaluation
    def _trace(self, n_inputs: int) -> FloatArray:
        if self._traces is None:
            return self._no_trace
        trace = np.empty((self.n_sensors, len(TRACE_FIELDS), n_inputs))
        self._traces.append(trace)
        return trace

    def _result(self, reward: float, clipped: IntArray, n: int | None = None) -> ActionEvaluation:
        """The action's evaluation, of ``n`` inputs (None: the state's count)."""
        st = self._state
        if self._method < 0:  # an integration without a kernel
            reward = float(self.integration(st.m_e.copy(), st.active.copy()))
        return ActionEvaluation.of_fresh_arrays(
            reward,
            st.m_e.copy(),
            st.active.copy(),
            self.sensor_names,
            int(st.inputs[0]) if n is None else n,
            clipped,
            ActionTrace.from_arrays(self._traces) if self._traces else None,
        )

    def begin_action(self, trace: bool = False) -> None:
        """Start an action: refit the predictors and reset ``M_E`` to 0.5 (Eq. 12).

        Both run in the first :meth:`observe`'s compiled call (or at once where the state
        is read or changed first: :attr:`state`, :meth:`freeze`, ...), to the same effect.

        Args:
            trace: Keep per-input traces for :meth:`end_action` to return.

        Raises:
            ActionStateError: If an action is already open.
        """
        if self._in_action:
            raise ActionStateError("begin_action() called twice; call end_action() first")
        self._clipped = np.zeros(self.n_sensors, dtype=np.int64)
        self._traces = [] if trace else None
        self._n_observed = 0
        self._in_action = self._begin_due = True

    def _settle(self) -> None:
        """Run the open action's deferred ``begin_action`` now (see :meth:`begin_action`)."""
        if self._begin_due:
            self._begin_due = False
            self._begin.call(*self._packed, self._state.scratch, *self._switches[:2])

    def observe(self, readings: SensorReadings) -> None:
        """Feed one input per sensor into the open action.

        Args:
            readings: Shape ``(n_sensors,)`` in sensor order, or ``{name: value}``.

        Raises:
            ActionStateError: If no action is open.
            SensorInputError: On input the generator refuses (``ReadingRules``); the
                generator is left exactly as it was.
        """
        if not self._in_action:
            raise ActionStateError("observe() called outside an action; call begin_action() first")
        block = self._rules.as_block(readings, single=True)  # one input: scratch has room
        trace = self._trace(1)
        accepted, reward = self._observe.call(
            *self._packed, self._state.scratch, block, self._rule_table, trace, self._method,
            self._params, self._clipped, self._begin_due, *self._switches,
        )  # fmt: skip
        self._begin_due = False  # the kernel began the action, even if it refused the input
        if not accepted:
            if self._traces:
                self._traces.pop()
            raise self._rules.refusal(readings, single=True)
        self._observed, self._n_observed = reward, self._n_observed + 1  # M* so far, inputs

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
        if self._n_observed == 0:
            raise ActionStateError(
                "end_action() called before any observe(); an action needs at least one "
                "input (the action stays open)"
            )
        reward = self._observed if self._method >= 0 else 0.0  # M* at the last input
        result = self._result(reward, self._clipped, self._n_observed)  # a fresh _clipped
        self._last_reward, self._in_action, self._traces = reward, False, None
        return result

    def check_block(self, block: SensorReadings) -> FloatArray:
        """Validate one action's inputs without changing anything.

        Args:
            block: Shape ``(n_inputs, n_sensors)``, or ``{name: (n_inputs,)}``.

        Returns:
            The block as float64, shape ``(n_inputs, n_sensors)`` in sensor order, clipped
            to the sensors' ranges (:class:`sgreward.core.inputs.ReadingRules`).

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
        reward, n_in = self._run(block, trace)
        result = self._result(reward, self._clipped, n_in)
        self._traces = None
        return result

    def evaluate_reward(self, block: SensorReadings) -> float:
        """``evaluate_action(block).reward``, without making the :class:`ActionEvaluation`.

        For an agent's step (the RL wrappers); :meth:`last_evaluation` makes the evaluation
        on demand. Raises as :meth:`evaluate_action` does.
        """
        reward, _ = self._run(block, False)
        if self._method < 0:  # an integration without a kernel
            reward = float(self.integration(self._state.m_e.copy(), self._state.active.copy()))
        return reward

    def last_evaluation(self) -> ActionEvaluation:
        """The last finished action's evaluation (raises ActionStateError before one)."""
        if self._in_action or self._last_reward is None:
            raise ActionStateError("last_evaluation() needs a finished action before it")
        return self._result(self._last_reward, self._clipped.copy())

    def _run(self, block: SensorReadings, trace: bool) -> tuple[float, int]:
        """One whole action in the compiled step: ``(M*, n_inputs)`` (and ``_clipped``)."""
        if self._in_action:
            raise ActionStateError(
                "evaluate_action() called inside a streaming action; call end_action() first"
            )
        data = self._rules.as_block(block, single=False)
        n_in = data.shape[0]
        self.prepare(n_in)
        self._traces = [] if trace else None
        clipped = np.empty(len(self.sensor_names), dtype=np.int64)
        accepted, reward = self._evaluate.call(
            *self._packed, self._state.scratch, data, self._rule_table,
            self._trace(n_in), self._method, self._params,
            clipped, *self._switches,
        )  # fmt: skip
        if not accepted:
            self._traces = None
            raise self._rules.refusal(block, single=False)
        self._clipped, self._last_reward = clipped, reward  # begin_action: a fresh _clipped
        return reward, n_in

    # ------------------------------------------------------------------ state
    def begin_episode(self) -> None:
        """Start an episode (a trial of the paper): thresholds restart if their scope is one.

        Only ``delta_scope = "episode"`` changes anything; :class:`sgreward.gym.SGRReward`
        calls this at every ``reset``.

        Raises:
            ActionStateError: If a streaming action is open.
        """
        if self._in_action:
            raise ActionStateError("begin_episode() inside an action; call end_action() first")
        if self.delta_scope == "episode":  # else nothing to do (and a compiled call saved)
            begin_episode(self._state)

    def reset(self) -> None:
        """Forget everything learned: thresholds, counters, histories, predictors."""
        self._set_state(self._new_state())
        self._in_action, self._begin_due, self._traces, self._last_reward = False, False, None, None
        self._clipped = np.zeros(self.n_sensors, dtype=np.int64)

    def copy(self) -> RewardGenerator:
        """An independent deep copy (e.g. to probe evaluations without changing learning)."""
        return copy.deepcopy(self)

    @property
    def frozen(self) -> bool:
        """Whether the generator is in evaluation mode (see :meth:`freeze`)."""
        return bool(self._state.glob[1] != 0.0)

    def freeze(self) -> None:
        """Evaluation mode: the thresholds (Eq. 3) and the predictors' fits stop adapting.

        Everything else runs as before (the input history still rolls, so predictions use
        the latest inputs; the no-input counter still counts), so a frozen generator rates
        an action exactly as the unfrozen one would with learning paused. Use it to
        evaluate an agent without letting the evaluation episodes teach the reward.
        """
        self._settle()
        self._state.glob[1] = 1.0

    def unfreeze(self) -> None:
        """Leave evaluation mode: thresholds and predictors adapt again."""
        self._settle()
        self._state.glob[1] = 0.0

    def save(self, path: str | Path) -> None:
        """Save the whole learned state and the sensors to ``path`` (a NumPy ``.npz``).

        :meth:`load` restores it bit for bit. No pickle is involved: the config (sensors,
        integration, ``gamma_e`` and options) is stored as JSON, the learned state as
        arrays, not the constants derived from the config nor the work space
        (:mod:`sgreward.core._savefile`).

        Raises:
            ActionStateError: If a streaming action is open.
            ConfigError: If the integration is not registered (:mod:`sgreward.registry`).
        """
        if self._in_action:
            raise ActionStateError("save() inside a streaming action; call end_action() first")
        options = {"delta_update": self.delta_update, "delta_scope": self.delta_scope}
        settings = Settings(self.specs, self.integration, self.gamma_e, options)
        data = encode(settings, self._state)
        write_atomic(Path(path), data)  # never a half-written file

    @classmethod
    def load(cls, path: str | Path) -> RewardGenerator:
        """A generator as :meth:`save` wrote it, learned state included.

        Nothing in the file is trusted (:class:`sgreward.core._savefile.SavedFile`): the
        constants are derived from its config, and every array's dtype, shape and values
        are checked before the generator can run on them.

        Raises:
            SavedStateError: (a :class:`ConfigError`) If the file is not such a file, or
                is damaged; the message names the file and the member.
        """
        with SavedFile(path) as saved:
            settings = saved.settings()
            try:
                gen = cls(
                    settings.specs, settings.integration, settings.gamma_e, **settings.options
                )
            except ConfigError as exc:
                raise saved.error(META, str(exc)) from None
            gen._set_state(saved.state(gen._state, gen.specs))
        return gen

    def learned_state(self) -> dict[str, dict[str, object]]:
        """A read-only snapshot of every sensor's learned state, keyed by sensor name.

        For inspection and tests; :meth:`save` and :meth:`load` restore a generator.
        """
        self._settle()
        return learned_state(self._state, self.specs)

    def __repr__(self) -> str:
        return (
            f"RewardGenerator(sensors={list(self.sensor_names)}, "
            f"integration={self.integration!r}, gamma_e={self.gamma_e}, "
            f"delta_update={self.delta_update!r}, delta_scope={self.delta_scope!r})"
        )
