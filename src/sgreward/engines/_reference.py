"""A deliberately plain implementation of SGR: one input at a time, the equations literally.

This is the oracle the tests compare the library against and the baseline the benchmarks
measure. It shares no numerical code with :mod:`sgreward.core.sensor` or
:mod:`sgreward.core.integration`: scalars and :mod:`math` only, scikit-learn's ``SVR`` refit at
every action (before every input, for ``fit_on = "action"``) and called the obvious way (one
``predict`` per input). Only the config
objects (:class:`~sgreward.core.sensor.SensorSpec`) are shared, and the reconstruction choices
documented in :mod:`sgreward.core.sensor` are followed.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from sgreward._validation import check_threshold_reading
from sgreward.core.generator import ActionEvaluation
from sgreward.core.inputs import ReadingRules
from sgreward.core.predictors import MAX_SVR_ITERATIONS
from sgreward.core.sensor import SensorSpec
from sgreward.core.state import DELTA_SCOPES, DELTA_UPDATES
from sgreward.errors import ActionStateError, ConfigError
from sgreward.registry import BUILTIN_INTEGRATIONS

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


def _units(spec: SensorSpec) -> tuple[float, float]:
    """``(lo, span)``: the predictor sees ``(x - lo) / span``."""
    if spec.predictor.units == "raw":
        return 0.0, 1.0
    return spec.min, spec.max - spec.min


@dataclass
class _Sensor:
    spec: SensorSpec
    delta: float
    d: float = 0.0
    history: list[float] = field(default_factory=list)
    model: object | None = None
    own: list[float] = field(default_factory=list)  # the action's inputs (fit_on "action")
    # per action
    total: float = 0.0
    count: int = 0
    m_e: float = 0.5
    active: bool = False


def _fit_svr(spec: SensorSpec, inputs: Sequence[float]) -> object | None:
    """scikit-learn's SVR on the (window, next) pairs of ``inputs``; None without a pair."""
    from sklearn.svm import SVR

    p = spec.predictor
    lo, span = _units(spec)
    scaled = [(v - lo) / span for v in inputs]
    xs = [scaled[j : j + p.window] for j in range(len(scaled) - p.window)]
    ys = [scaled[j + p.window] for j in range(len(scaled) - p.window)]
    if not ys:
        return None
    svr = SVR(kernel="rbf", C=p.c, epsilon=p.epsilon, gamma=p.gamma, max_iter=MAX_SVR_ITERATIONS)
    model: object = svr.fit(xs, ys)
    return model


def _need_sklearn() -> None:
    """Refuse at construction, in one line, when the ``reference`` extra is not installed."""
    try:
        import sklearn.svm  # noqa: F401
    except ImportError:
        raise ConfigError(
            "the reference engine needs scikit-learn: pip install 'sgreward[reference]'",
            field="engine",
        ) from None


class ReferenceGenerator:
    """Literal per-input SGR with the streaming API of :class:`~sgreward.RewardGenerator`.

    It accepts and refuses exactly what the fast engine does (the same
    :class:`~sgreward.core.inputs.ReadingRules` and call-order rules), implements only the
    paper's SVR predictor and refuses other predictor kinds.

    Args:
        sensors: Sensor specs (only SVR predictors are supported here).
        integration: ``"logarithmic"`` or ``"weighted_average"``.
        gamma_e: Discount rate of Eq. 12.
        rho: Eq. 16's constant. x: Eq. 15's ``(x1, x2, x3, x4)``.

    Raises:
        ConfigError: If a sensor's predictor is not an SVR, or scikit-learn is not installed
            (``pip install 'sgreward[reference]'``).
    """

    def __init__(
        self,
        sensors: Sequence[SensorSpec],
        integration: str = "logarithmic",
        gamma_e: float = 0.02,
        rho: float = 1.0,
        x: tuple[float, float, float, float] = (2.0, 2.4, 0.5, 1.1),
        delta_update: str = "input",
        delta_scope: str = "run",
    ):
        _need_sklearn()
        for spec in sensors:
            if spec.predictor.kind != "svr":
                raise ConfigError(
                    f"sensor {spec.name!r}: the reference engine implements only the paper's "
                    f"SVR predictor, not kind = {spec.predictor.kind!r}; use engine='fast'",
                    field="kind",
                )
        self.sensors = [_Sensor(s, float(s.delta0)) for s in sensors]
        self._rules = ReadingRules.from_specs(sensors)
        self.integration = integration
        self.gamma_e = gamma_e
        self.rho = rho
        self.x = x
        self.delta_update, self.delta_scope = check_threshold_reading(
            "ReferenceGenerator", delta_update, delta_scope, DELTA_UPDATES, DELTA_SCOPES
        )
        self._in_action = False
        self._clipped = np.zeros(len(self.sensors), dtype=np.int64)

    def begin_action(self) -> None:
        """Refit every sensor's SVR on its last H inputs; M_E <- 0.5.

        Raises:
            ActionStateError: If an action is already open.
        """
        if self._in_action:
            raise ActionStateError("begin_action() called twice; call end_action() first")
        for s in self.sensors:
            # Eq. 3 once per action (the last action's mean), then the action scope
            if self.delta_update != "input" and s.count > 0:
                beta = s.spec.beta
                rate = beta if self.delta_update == "action" else 1.0 - (1.0 - beta) ** s.count
                s.delta = s.delta + rate * (min(s.total / s.count, s.spec.max) - s.delta)
            if self.delta_scope == "action":
                s.delta = float(s.spec.delta0)
            if s.spec.predictor.fit_on == "history":
                s.model = _fit_svr(s.spec, s.history)
            s.total, s.count, s.m_e, s.active, s.own = 0.0, 0, 0.5, False, []
        self._clipped = np.zeros(len(self.sensors), dtype=np.int64)
        self._in_action = True

    def observe(self, readings: object) -> None:
        """One input per sensor, Eqs. 1-12 literally.

        Raises:
            ActionStateError: If no action is open.
            SensorInputError: On a reading the fast engine refuses too; nothing changes.
        """
        if not self._in_action:
            raise ActionStateError("observe() called outside an action; call begin_action() first")
        block, clipped = self._rules.check(readings, single=True)
        self._clipped += clipped
        for s, value in zip(self.sensors, block[0].tolist(), strict=True):
            spec = s.spec
            x = float(value)
            # Eq. 2: mean of the action's inputs so far.
            s.total += x
            s.count += 1
            mu = s.total / s.count
            # Eq. 1 with the threshold before this input's update (a step where delta = max),
            # then Eq. 3.
            num = mu - (spec.max + s.delta) / 2.0
            den = spec.n * (spec.max - s.delta)
            step = math.copysign(math.inf, num) if num != 0.0 else 0.0
            z = num / den if den != 0.0 else step
            e_m = 1.0 / (1.0 + math.exp(z)) if z < 700 else 0.0
            if self.delta_update == "input":  # never past max
                s.delta = s.delta + spec.beta * (min(mu, spec.max) - s.delta)
            # Eqs. 4-6: predict from the L inputs before this one.
            e_p = 1.0
            window = spec.predictor.window
            past = s.history
            if spec.predictor.fit_on == "action":  # refit on the action's inputs before x
                past = s.own[-spec.predictor.history :]
                s.model = _fit_svr(spec, past)
            if s.model is not None and len(past) >= window:
                lo, span = _units(spec)
                feats = [(v - lo) / span for v in past[-window:]]
                pred = lo + span * float(s.model.predict([feats])[0])  # type: ignore[attr-defined]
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
            s.own.append(x)

    def end_action(self) -> ActionEvaluation:
        """The action's ``M*``, ``M_E`` and active mask (Eqs. 13-17).

        Raises:
            ActionStateError: If no action is open, or no input was observed in it.
        """
        if not self._in_action:
            raise ActionStateError(
                "end_action() called outside an action; call begin_action() first"
            )
        if self.sensors[0].count == 0:
            raise ActionStateError(
                "end_action() called before any observe(); an action needs at least one "
                "input (the action stays open)"
            )
        self._in_action = False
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
            clipped=self._clipped.copy(),
        )

    def check_block(self, block: object) -> NDArray[np.float64]:
        """Validate a block of shape (n_inputs, n_sensors) without changing anything.

        Raises:
            SensorInputError: As the fast engine's ``check_block``.
        """
        return self._rules.check(block, single=False)[0]

    def evaluate_action(self, block: object) -> ActionEvaluation:
        """One action's block of shape (n_inputs, n_sensors), input by input.

        Raises:
            ActionStateError: If a streaming action is open.
            SensorInputError: If the fast engine would refuse the block (checked before
                anything changes).
        """
        if self._in_action:
            raise ActionStateError(
                "evaluate_action() called inside a streaming action; call end_action() first"
            )
        data, clipped = self._rules.check(block, single=False)
        self.begin_action()
        for row in data:
            self.observe(row)
        return dataclasses.replace(self.end_action(), clipped=clipped)

    @property
    def sensor_names(self) -> tuple[str, ...]:
        """Names of the sensors, in column order."""
        return tuple(s.spec.name for s in self.sensors)

    def copy(self) -> ReferenceGenerator:
        """An independent deep copy."""
        return copy.deepcopy(self)

    def begin_episode(self) -> None:
        """Start an episode: thresholds back to ``delta0`` if their scope is one.

        Raises:
            ActionStateError: If an action is open.
        """
        if self._in_action:
            raise ActionStateError("begin_episode() inside an action; call end_action() first")
        if self.delta_scope == "episode":
            for s in self.sensors:
                s.delta, s.total, s.count = float(s.spec.delta0), 0.0, 0

    def reset(self) -> None:
        """Forget everything learned."""
        self.sensors = [_Sensor(s.spec, float(s.spec.delta0)) for s in self.sensors]
        self._in_action = False

    @classmethod
    def from_config(cls, config: SGRConfig, integration: str | None = None) -> ReferenceGenerator:
        """The reference generator for a config (same arguments as ``RewardGenerator``)."""
        name = config.integration if integration is None else integration
        config.integration_method(name)  # validates the name
        if name not in BUILTIN_INTEGRATIONS:
            raise ConfigError(
                f"the reference engine implements the paper's integrations "
                f"({', '.join(BUILTIN_INTEGRATIONS)}), not {name!r}; use engine='fast'",
                field="method",
            )
        wa = config.weighted_average
        return cls(
            config.sensors,
            name,
            config.gamma_e,
            rho=config.logarithmic.rho,
            x=(wa.x1, wa.x2, wa.x3, wa.x4),
            delta_update=config.delta_update,
            delta_scope=config.delta_scope,
        )
