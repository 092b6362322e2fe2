"""What a generator returns and shows: an action's evaluation, its traces, a sensor's state.

:class:`ActionEvaluation` is the result of one action (Eqs. 12-17), :class:`ActionTrace`
its per-input traces (Eqs. 1-12), :class:`SensorState` a read-only view of what one sensor
has learned (Eqs. 3, 8, 5-6).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sgreward._types import FloatArray, IntArray
from sgreward.core.sensor import TRACE_FIELDS, SensorSpec
from sgreward.core.state import GeneratorState

__all__ = ["ActionEvaluation", "ActionTrace", "SensorState", "learned_state"]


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
    def from_arrays(cls, parts: Sequence[FloatArray]) -> ActionTrace:
        """Join the step's trace arrays, each ``(n_sensors, 9, n_inputs_k)``, in order."""
        rows = np.concatenate(list(parts), axis=2).transpose(1, 2, 0)  # (9, n_inputs, n)
        fields = dict(zip(TRACE_FIELDS, rows, strict=True))
        m = fields.pop("m").astype(np.int64)
        return cls(m=m, **{k: np.ascontiguousarray(v) for k, v in fields.items()})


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
        clipped: Inputs of each sensor outside its ``[min, max]``: clipped to it, or kept
            for ``out_of_range = "keep"``; shape ``(n_sensors,)``.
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
        return dict(zip(self.sensor_names, self.evaluations.tolist(), strict=True))

    @classmethod
    def of_fresh_arrays(
        cls,
        reward: float,
        evaluations: FloatArray,
        active: NDArray[np.bool_],
        sensor_names: tuple[str, ...],
        n_inputs: int,
        clipped: IntArray,
        trace: ActionTrace | None = None,
    ) -> ActionEvaluation:
        """The evaluation of arrays no one else holds.

        Made without a frozen dataclass's ``__init__`` (about 1 us less: an RL step makes
        one each); the fields are those of the constructor.
        """
        made = object.__new__(cls)
        made.__dict__.update(
            reward=reward,
            evaluations=evaluations,
            active=active,
            sensor_names=sensor_names,
            n_inputs=n_inputs,
            clipped=clipped,
            trace=trace,
        )
        return made


class SensorState:
    """What one sensor of a generator has learned (a read-only view of its state).

    Attributes:
        spec: The sensor's constants.
    """

    def __init__(self, state: GeneratorState, index: int, spec: SensorSpec):
        self._state = state
        self._index = index
        self.spec = spec

    @property
    def delta(self) -> float:
        """The threshold ``delta`` (Eq. 3), sensor units."""
        return float(self._state.delta[self._index])

    @property
    def d(self) -> float:
        """The no-input counter ``d`` (Eq. 8), in inputs."""
        return float(self._state.d[self._index])

    @property
    def history(self) -> FloatArray:
        """The sensor's last ``H`` inputs, oldest first (a copy)."""
        return self._state.hist[self._index, : self._state.hist_len[self._index]].copy()

    @property
    def fitted(self) -> bool:
        """Whether the input predictor has been fitted (or needs no fit)."""
        return self.spec.predictor.kind == "last" or bool(self._state.slot[self._index] >= 0)

    def __repr__(self) -> str:
        return (
            f"SensorState({self.spec.name!r}, delta={self.delta:.6g}, d={self.d:.6g}, "
            f"history={int(self._state.hist_len[self._index])})"
        )


def learned_state(st: GeneratorState, specs: Sequence[SensorSpec]) -> dict[str, dict[str, object]]:
    """A snapshot of every sensor's learned state, keyed by sensor name.

    Returns:
        ``{name: {"delta", "d", "history", "predictor"}}``: the threshold (Eq. 3), the
        no-input counter (Eq. 8), the last ``H`` inputs, and the current fit (its history,
        coefficients, support vector indices, intercept and gamma; ``None`` before one).
    """
    out: dict[str, dict[str, object]] = {}
    for i, spec in enumerate(specs):
        slot = int(st.slot[i])
        fit = (
            None
            if slot < 0
            else {
                "history": st.cache_hist[i, slot, : st.cache_len[i, slot]].copy(),
                "coef": st.cache_coef[i, slot, : st.cache_terms[i, slot]].copy(),
                "index": st.cache_index[i, slot, : st.cache_terms[i, slot]].copy(),
                "intercept": float(st.cache_b[i, slot, 0]),
                "gamma": float(st.cache_b[i, slot, 1]),
            }
        )
        out[spec.name] = {
            "delta": float(st.delta[i]),
            "d": float(st.d[i]),
            "history": st.hist[i, : st.hist_len[i]].copy(),
            "predictor": fit,
        }
    return out
