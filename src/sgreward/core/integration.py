"""Integration of the sensor evaluations of one action into one evaluation for learning.

Two methods, both callable on an array of per-sensor evaluations ``M_E`` (Eq. 12) whose
last axis runs over sensors and whose leading axes are a batch:

* :class:`WeightedAverageIntegration`: the prior method, Eqs. 13-15, as printed;
* :class:`LogarithmicIntegration`: the proposed method, Eqs. 16-17.

Only *active* sensors are integrated (section 2.3: those whose ``m != 0`` at some input of
the action). Pass the mask explicitly; without one, entries exactly equal to 0.5 are taken
as inactive, the paper's convention in Tables 6-7 (``M_E`` starts at 0.5 every action and
only moves when a dangerous input arrives). With no active sensor both methods return 0.0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sgreward._jit import jit
from sgreward._types import FloatArray
from sgreward._validation import check_number, config_error
from sgreward.core.indicators import NEUTRAL_EVALUATION
from sgreward.core.inputs import real_array
from sgreward.errors import SensorInputError

__all__ = [
    "INTEGRATIONS",
    "INTEGRATION_CODES",
    "Integration",
    "LogarithmicIntegration",
    "WeightedAverageIntegration",
    "active_mask",
    "integrate_row",
    "log_integration",
    "log_integration_row",
    "weighted_average",
    "weighted_average_row",
]

IntegrationName = Literal["logarithmic", "weighted_average"]


@jit
def log_integration_row(ev: NDArray[np.float64], mask: NDArray[np.bool_], rho: float) -> float:
    """Eqs. 16-17 for one action: ``-ln(1 + rho * sum_active(1 - M_E))``.

    Args:
        ev: ``M_E`` per sensor, shape ``(n_sensors,)``.
        mask: Active sensors, shape ``(n_sensors,)``.
        rho: Eq. 16's constant.
    """
    danger = 0.0
    for i in range(ev.shape[0]):
        if mask[i]:
            danger += 1.0 - ev[i]
    return 0.0 - math.log1p(rho * danger)


@jit
def weighted_average_row(
    ev: NDArray[np.float64],
    mask: NDArray[np.bool_],
    x1: float,
    x2: float,
    x3: float,
    x4: float,
) -> float:
    """Eqs. 13-15 for one action.

    Where the weights cancel (``|sum w| <= 1e-12 sum |w|``, including an exact zero) Eq. 14
    is undefined or pure rounding error, and the plain mean of the active ``M'`` is
    returned instead; so the result is finite for every accepted ``x1..x4``.

    Args:
        ev: ``M_E`` per sensor, shape ``(n_sensors,)``.
        mask: Active sensors, shape ``(n_sensors,)``.
        x1: Eq. 15's decay.
        x2: Eq. 15's angular frequency.
        x3: Eq. 15's phase.
        x4: Eq. 15's normaliser (non-zero).
    """
    num = 0.0
    den = 0.0
    size = 0.0
    plain = 0.0
    count = 0
    for i in range(ev.shape[0]):
        if mask[i]:
            m_prime = 2.0 * ev[i] - 1.0  # Eq. 13
            u = m_prime + 1.0
            w = math.exp(-x1 * u) * math.cos(x2 * u + x3) / x4  # Eq. 15
            num += w * m_prime
            den += w
            size += abs(w)
            plain += m_prime
            count += 1
    if count == 0:
        return 0.0
    if abs(den) <= 1e-12 * size:
        return plain / count
    return num / den  # Eq. 14


@jit
def log_integration(
    ev: NDArray[np.float64], mask: NDArray[np.bool_], rho: float
) -> NDArray[np.float64]:
    """:func:`log_integration_row` over the rows of ``(m, n_sensors)`` arrays -> ``(m,)``."""
    out = np.empty(ev.shape[0])
    for r in range(ev.shape[0]):
        out[r] = log_integration_row(ev[r], mask[r], rho)
    return out


@jit
def weighted_average(
    ev: NDArray[np.float64],
    mask: NDArray[np.bool_],
    x1: float,
    x2: float,
    x3: float,
    x4: float,
) -> NDArray[np.float64]:
    """:func:`weighted_average_row` over the rows of ``(m, n_sensors)`` arrays -> ``(m,)``."""
    out = np.empty(ev.shape[0])
    for r in range(ev.shape[0]):
        out[r] = weighted_average_row(ev[r], mask[r], x1, x2, x3, x4)
    return out


@jit
def integrate_row(
    kind: int, params: NDArray[np.float64], ev: NDArray[np.float64], mask: NDArray[np.bool_]
) -> float:
    """``M*`` of one action by the integration ``kind`` (:data:`INTEGRATION_CODES`).

    Args:
        kind: 0 for Eqs. 16-17 (``params[0]`` = rho), 1 for Eqs. 13-15 (``params`` = x1..x4),
            -1 for a method without a kernel (``M*`` is then NaN: the caller integrates).
        params: The method's constants, shape ``(4,)``.
        ev: ``M_E`` per sensor, shape ``(n_sensors,)``.
        mask: Active sensors, shape ``(n_sensors,)``.
    """
    if kind < 0:
        return math.nan
    if kind == 0:
        return log_integration_row(ev, mask, params[0])
    return weighted_average_row(ev, mask, params[0], params[1], params[2], params[3])


def active_mask(evaluations: ArrayLike, active: ArrayLike | None = None) -> NDArray[np.bool_]:
    """The mask of sensors to integrate.

    Args:
        evaluations: Per-sensor evaluations ``M_E``, shape ``(..., n_sensors)``.
        active: Optional boolean mask of the same shape (or broadcastable to it).

    Returns:
        Boolean array of the shape of ``evaluations``: ``active`` if given, else
        ``evaluations != 0.5``.
    """
    ev = np.asarray(evaluations, dtype=np.float64)
    if active is None:
        return np.asarray(ev != NEUTRAL_EVALUATION)
    mask = np.asarray(active)
    if mask.dtype != np.bool_:
        raise SensorInputError(f"active mask must be boolean, got dtype {mask.dtype}")
    if mask.shape == ev.shape:
        return mask
    try:
        return np.broadcast_to(mask, ev.shape).copy()
    except ValueError:
        raise SensorInputError(
            f"active mask of shape {mask.shape} does not match evaluations of shape {ev.shape}"
        ) from None


def _check_evaluations(evaluations: ArrayLike) -> FloatArray:
    ev = real_array(evaluations, "evaluations", None)  # no text, booleans, None, objects
    if ev.ndim == 0:
        raise SensorInputError(
            "evaluations must have a sensor axis: pass shape (n_sensors,) or (..., n_sensors)"
        )
    if not ((ev >= 0.0) & (ev <= 1.0)).all():  # also false for NaN: then say which
        bad = ~((ev >= 0.0) & (ev <= 1.0))
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        value = float(ev[idx])
        reason = "is not finite" if not np.isfinite(value) else f"is {value!r}, outside [0, 1]"
        raise SensorInputError(f"evaluation at index {idx} {reason}")
    return ev


@runtime_checkable
class Integration(Protocol):
    """An integration method: per-sensor ``M_E`` of shape (..., n_sensors) -> M* of shape (...)."""

    name: ClassVar[str]

    def __call__(self, evaluations: ArrayLike, active: ArrayLike | None = None) -> FloatArray:
        """Integrate the active sensors' evaluations into the evaluation for learning."""
        ...


@dataclass(frozen=True)
class LogarithmicIntegration:
    """The proposed integration by logarithmic transformation, Eqs. 16-17.

    ``M*_prop = M_prop - 1 = -ln(1 + rho * sum_active(1 - M_E))``

    It falls strictly whenever an active sensor's evaluation falls or a dangerous sensor
    is added, which is the property the weighted average lacks (section 3).

    Attributes:
        rho: Scale of the summed danger (> 0); the paper uses 1.0.
    """

    rho: float = 1.0
    name: ClassVar[str] = "logarithmic"

    def kernel_params(self) -> tuple[int, FloatArray]:
        """``(kind, params)`` for :func:`integrate_row`."""
        return INTEGRATION_CODES[self.name], np.array([self.rho, 0.0, 0.0, 0.0])

    def __post_init__(self) -> None:
        check_number(
            "LogarithmicIntegration",
            "rho",
            self.rho,
            gt=0,
            le=1e6,
            why="Eq. 16's scale of the summed danger",
        )

    def __call__(self, evaluations: ArrayLike, active: ArrayLike | None = None) -> FloatArray:
        """Eqs. 16-17 over the last axis.

        Args:
            evaluations: ``M_E`` in ``[0, 1]``, shape ``(..., n_sensors)``.
            active: Optional boolean mask, same shape; default ``evaluations != 0.5``.

        Returns:
            ``M*_prop`` in ``[-ln(1 + rho * n_sensors), 0]``, shape ``(...)``.
        """
        ev = _check_evaluations(evaluations)
        mask = active_mask(ev, active)
        rows = np.ascontiguousarray(ev).reshape(math.prod(ev.shape[:-1]), ev.shape[-1])
        out = log_integration(rows, np.ascontiguousarray(mask).reshape(rows.shape), self.rho)
        return out.reshape(ev.shape[:-1])


@dataclass(frozen=True)
class WeightedAverageIntegration:
    """The prior integration by weighted average, Eqs. 13-15, as printed in the paper.

    ``M' = 2 M_E - 1`` (Eq. 13),
    ``w(M') = exp(-x1 (M' + 1)) cos(x2 (M' + 1) + x3) / x4`` (Eq. 15),
    ``M*_prev = sum(w M') / sum(w)`` over active sensors (Eq. 14).

    With one active sensor the weight cancels and ``M*_prev = 2 M_E - 1`` (Table 6's
    single-danger rows). The printed Eq. 15 does not reproduce Table 6's two-danger rows
    (-0.793856 and -0.911965 here against the paper's -0.756178 and -0.824031); see the
    README. ``x4`` cancels in Eq. 14. The cosine makes weights negative for
    ``M_E > (pi/2 - x3) / (2 x2)`` (0.223 at the paper's values); where the weights sum to
    exactly zero Eq. 14 is undefined and the plain mean of the active ``M'`` is returned.

    Attributes:
        x1: Decay of the weight with ``M'`` (paper: 2.0).
        x2: Angular frequency of the weight (paper: 2.4).
        x3: Phase of the weight (paper: 0.5).
        x4: Normaliser of the weight, non-zero (paper: 1.1).
    """

    x1: float = 2.0
    x2: float = 2.4
    x3: float = 0.5
    x4: float = 1.1
    name: ClassVar[str] = "weighted_average"

    def kernel_params(self) -> tuple[int, FloatArray]:
        """``(kind, params)`` for :func:`integrate_row`."""
        return INTEGRATION_CODES[self.name], np.array([self.x1, self.x2, self.x3, self.x4])

    def __post_init__(self) -> None:
        owner = "WeightedAverageIntegration"
        why = "so that Eq. 15's weights stay finite"
        check_number(owner, "x1", self.x1, ge=-100, le=100, why=why)
        check_number(owner, "x2", self.x2, ge=-1e3, le=1e3, why=why)
        check_number(owner, "x3", self.x3, ge=-1e3, le=1e3, why=why)
        check_number(owner, "x4", self.x4, ge=-1e6, le=1e6, why=why)
        if abs(self.x4) < 1e-6:
            raise config_error(
                owner, "x4", f"x4 must be non-zero with |x4| >= 1e-06, got {self.x4!r} ({why})"
            )

    def __call__(self, evaluations: ArrayLike, active: ArrayLike | None = None) -> FloatArray:
        """Eqs. 13-15 over the last axis.

        Args:
            evaluations: ``M_E`` in ``[0, 1]``, shape ``(..., n_sensors)``.
            active: Optional boolean mask, same shape; default ``evaluations != 0.5``.

        Returns:
            ``M*_prev``, shape ``(...)``; 0.0 where no sensor is active.
        """
        ev = _check_evaluations(evaluations)
        mask = active_mask(ev, active)
        rows = np.ascontiguousarray(ev).reshape(math.prod(ev.shape[:-1]), ev.shape[-1])
        flat_mask = np.ascontiguousarray(mask).reshape(rows.shape)
        out = weighted_average(rows, flat_mask, self.x1, self.x2, self.x3, self.x4)
        return out.reshape(ev.shape[:-1])


#: The methods' codes in :func:`integrate_row`.
INTEGRATION_CODES: dict[str, int] = {"logarithmic": 0, "weighted_average": 1}

#: Integration classes by their config name.
INTEGRATIONS: dict[str, type[LogarithmicIntegration] | type[WeightedAverageIntegration]] = {
    "logarithmic": LogarithmicIntegration,
    "weighted_average": WeightedAverageIntegration,
}
