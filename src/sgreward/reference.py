"""A deliberately plain implementation of SGR: one input at a time, the equations literally.

This is the oracle the tests compare the library against and the baseline the benchmarks
measure. It shares no numerical code with :mod:`sgreward.sensor` or
:mod:`sgreward.integration`: scalars and :mod:`math` only, scikit-learn's ``SVR`` refit at
every action and called the obvious way (one ``predict`` per input). Only the config
objects (:class:`~sgreward.sensor.SensorSpec`) are shared, and the reconstruction choices
documented in :mod:`sgreward.sensor` are followed.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sgreward.errors import SensorInputError
from sgreward.generator import ActionEvaluation
from sgreward.sensor import SensorSpec

if TYPE_CHECKING:
    from sgreward.config import SGRConfig

__all__ = ["ReferenceGenerator", "reference_logarithmic", "reference_weighted_average"]


def reference_logarithmic(
    evaluations: Sequence[float], active: Sequence[bool], rho: float
) -> float:
    """Eqs. 16-17 for one action: ``1 - ln(1 + rho sum(1 - M_E)) - 1``."""
    total = 0.0
    for m_e, on in zip(evaluations, active, strict=True):
        if on:
            total += 1.0 - m_e
    m_prop = 1.0 - math.log(1.0 + rho * total)
    return m_prop - 1.0


def reference_weighted_average(
    evaluations: Sequence[float],
    active: Sequence[bool],
    x1: float,
    x2: float,
    x3: float,
    x4: float,
) -> float:
    """Eqs. 13-15 for one action, as printed; 0.0 without an active sensor."""
    num = den = 0.0
    used = []
    for m_e, on in zip(evaluations, active, strict=True):
        if not on:
            continue
        mp = 2.0 * m_e - 1.0  # Eq. 13
        w = math.exp(-x1 * (mp + 1.0)) * math.cos(x2 * (mp + 1.0) + x3) / x4  # Eq. 15
        num += w * mp
        den += w
        used.append(mp)
    if not used:
        return 0.0
    if den == 0.0:
        return sum(used) / len(used)
    return num / den  # Eq. 14


@dataclass
class _Sensor:
    spec: SensorSpec
    delta: float
    d: float = 0.0
    history: list[float] = field(default_factory=list)
    model: object | None = None
    # per action
    total: float = 0.0
    count: int = 0
    m_e: float = 0.5
    active: bool = False


class ReferenceGenerator:
    """Literal per-input SGR with the streaming API of :class:`~sgreward.RewardGenerator`.

    Args:
        sensors: Sensor specs (only SVR predictors are supported here).
        integration: ``"logarithmic"`` or ``"weighted_average"``.
        gamma_e: Discount rate of Eq. 12.
        rho: Eq. 16's constant. x: Eq. 15's ``(x1, x2, x3, x4)``.
    """

    def __init__(
        self,
        sensors: Sequence[SensorSpec],
        integration: str = "logarithmic",
        gamma_e: float = 0.02,
        rho: float = 1.0,
        x: tuple[float, float, float, float] = (2.0, 2.4, 0.5, 1.1),
    ):
        self.sensors = [_Sensor(s, float(s.delta0)) for s in sensors]
        self.integration = integration
        self.gamma_e = gamma_e
        self.rho = rho
        self.x = x

    def begin_action(self) -> None:
        """Refit every sensor's SVR on its last H inputs; M_E <- 0.5."""
        from sklearn.svm import SVR

        for s in self.sensors:
            p = s.spec.predictor
            scaled = [(v - s.spec.min) / (s.spec.max - s.spec.min) for v in s.history]
            xs = [scaled[j : j + p.window] for j in range(len(scaled) - p.window)]
            ys = [scaled[j + p.window] for j in range(len(scaled) - p.window)]
            if ys:
                s.model = SVR(kernel="rbf", C=p.c, epsilon=p.epsilon, gamma=p.gamma).fit(xs, ys)
            s.total, s.count, s.m_e, s.active = 0.0, 0, 0.5, False

    def observe(self, readings: Sequence[float]) -> None:
        """One input per sensor, Eqs. 1-12 literally."""
        for s, value in zip(self.sensors, readings, strict=True):
            spec = s.spec
            x = float(value)
            # Eq. 2: mean of the action's inputs so far.
            s.total += x
            s.count += 1
            mu = s.total / s.count
            # Eq. 1 with the threshold before this input's update, then Eq. 3.
            z = (mu - (spec.max + s.delta) / 2.0) / (spec.n * (spec.max - s.delta))
            e_m = 1.0 / (1.0 + math.exp(z)) if z < 700 else 0.0
            s.delta = s.delta + spec.beta * (mu - s.delta)
            # Eqs. 4-6: predict from the L inputs before this one.
            e_p = 1.0
            window = spec.predictor.window
            if s.model is not None and len(s.history) >= window:
                feats = [(v - spec.min) / (spec.max - spec.min) for v in s.history[-window:]]
                pred = spec.min + (spec.max - spec.min) * float(s.model.predict([feats])[0])  # type: ignore[attr-defined]
                e_p = math.exp(-((x - pred) ** 2) / spec.s)
            # Eqs. 7-8.
            s.d = s.d + 1.0 if x == 0.0 else spec.gamma_t * s.d
            e_t = math.exp(-s.d / spec.k)
            # Eqs. 9-11.
            low = [e for e in (e_m, e_p, e_t) if e < 0.5]
            if low:
                e = math.exp(sum(math.log(v) if v > 0 else -math.inf for v in low) / len(low))
                s.active = True
            else:
                e = 0.5
            # Eq. 12.
            s.m_e = s.m_e + self.gamma_e * (e - s.m_e)
            s.history.append(x)
            del s.history[: -spec.predictor.history]

    def end_action(self) -> ActionEvaluation:
        """The action's ``M*``, ``M_E`` and active mask (Eqs. 13-17)."""
        evaluations = [s.m_e for s in self.sensors]
        active = [s.active for s in self.sensors]
        if self.integration == "logarithmic":
            reward = reference_logarithmic(evaluations, active, self.rho)
        else:
            reward = reference_weighted_average(evaluations, active, *self.x)
        return ActionEvaluation(
            reward=reward,
            evaluations=np.array(evaluations),
            active=np.array(active, dtype=bool),
            sensor_names=self.sensor_names,
            n_inputs=self.sensors[0].count,
        )

    def check_block(self, block: ArrayLike) -> NDArray[np.float64]:
        """Validate a block of shape (n_inputs, n_sensors) without changing anything.

        Raises:
            SensorInputError: If the block is not finite or has the wrong shape.
        """
        data: NDArray[np.float64] = np.asarray(block, dtype=np.float64)
        if data.ndim != 2 or data.shape[1] != len(self.sensors) or data.shape[0] == 0:
            raise SensorInputError(
                f"block has shape {data.shape}, expected (n_inputs, {len(self.sensors)})"
            )
        if not np.isfinite(data).all():
            index, column = (int(i) for i in np.argwhere(~np.isfinite(data))[0])
            name = self.sensor_names[column]
            raise SensorInputError(
                f"sensor {name!r} input {index} is {data[index, column]}", sensor=name, index=index
            )
        return data

    def evaluate_action(self, block: ArrayLike) -> ActionEvaluation:
        """One action's block of shape (n_inputs, n_sensors), input by input.

        Raises:
            SensorInputError: If the block is not finite or has the wrong shape (checked
                before anything changes, as in the fast engine).
        """
        data = self.check_block(block)
        self.begin_action()
        for row in data:
            self.observe(row.tolist())
        return self.end_action()

    @property
    def sensor_names(self) -> tuple[str, ...]:
        """Names of the sensors, in column order."""
        return tuple(s.spec.name for s in self.sensors)

    def copy(self) -> ReferenceGenerator:
        """An independent deep copy."""
        return copy.deepcopy(self)

    def reset(self) -> None:
        """Forget everything learned."""
        self.sensors = [_Sensor(s.spec, float(s.spec.delta0)) for s in self.sensors]

    @classmethod
    def from_config(cls, config: SGRConfig, integration: str | None = None) -> ReferenceGenerator:
        """The reference generator for a config (same arguments as ``RewardGenerator``)."""
        name = config.integration if integration is None else integration
        config.integration_method(name)  # validates the name
        wa = config.weighted_average
        return cls(
            config.sensors,
            name,
            config.gamma_e,
            rho=config.logarithmic.rho,
            x=(wa.x1, wa.x2, wa.x3, wa.x4),
        )
