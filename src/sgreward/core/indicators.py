"""Evaluation indicators (section 2.2, Eqs. 1, 4, 7) and their combination (Eqs. 9-11).

The compiled scalar kernels here (:func:`magnitude_exponent`, :func:`logistic`,
:func:`predictability_exponent`, :func:`no_input_exponent`, :func:`combine_indicators`)
are the one implementation of each equation: the sensor pass
(:func:`sgreward.core.sensor.sensor_pass`) calls them, and the public functions, which
broadcast over numpy arrays and return ``float64`` arrays (0-d for scalar input), wrap them.

Contract: every result lies in ``[0, 1]`` for every accepted argument, with no
floating-point warning and no NaN. Accepted are: any value but NaN for ``mu``, the error
``D`` and the counter ``d`` (infinities give the limits, e.g. ``E_M(mu = inf) = 0``);
finite ``delta`` and ``max``; finite constants ``N``, ``S``, ``k`` > 0; a counter
``d >= 0``. Anything else raises :class:`~sgreward.errors.SensorInputError` (a value) or
:class:`~sgreward.errors.ConfigError` (a constant), naming the argument.

Every indicator targets displeasure: a value below 0.5 indicates danger.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sgreward._jit import jit
from sgreward._types import FloatArray
from sgreward._validation import config_error
from sgreward.core.inputs import real_array
from sgreward.errors import SensorInputError

__all__ = [
    "BELOW_LN2",
    "DANGER_THRESHOLD",
    "NEUTRAL_EVALUATION",
    "combine",
    "combine_indicators",
    "combine_with_count",
    "logistic",
    "magnitude",
    "magnitude_exponent",
    "no_input",
    "no_input_exponent",
    "predictability",
    "predictability_exponent",
]

#: Indicators strictly below this value indicate danger (Eq. 10).
DANGER_THRESHOLD = 0.5
#: The sensor evaluation when no indicator indicates danger (Eq. 9, m = 0), and where
#: ``M_E`` starts every action (Eq. 12).
NEUTRAL_EVALUATION = 0.5
#: An exponent ``x`` below this gives ``exp(-x) > 0.50002``: no danger (0.6931 < ln 2, so
#: the kernels may skip the exponential and take 1.0).
BELOW_LN2 = 0.6931

_MAGNITUDE, _PREDICTABILITY, _NO_INPUT = 0, 1, 2


# ---------------------------------------------------------------------- the kernels
@jit(inline=True)
def magnitude_exponent(mu: float, delta: float, vmax: float, n: float) -> float:
    """The exponent ``z`` of Eq. 1, ``E_M = 1 / (1 + exp(z))``; defined for every argument.

    ``z = (mu - (max + delta) / 2) / (N (max - delta))``. Where ``delta == max`` the sigmoid
    is a step at ``mu = max`` (``z = +-inf``, or 0 exactly on the step). Where the formula's
    intermediates overflow (arguments near the float64 limit) or ``mu`` is infinite, the
    same ratio is taken on the arguments scaled by a power of two, so the result is the
    correct value or limit, never NaN.

    Args:
        mu: Mean of the action's inputs so far (Eq. 2); finite or +-inf, not NaN.
        delta: Threshold (Eq. 3), finite.
        vmax: ``max_i``, finite.
        n: ``N_i``, finite and > 0.
    """
    num = mu - (vmax + delta) / 2.0
    den = n * (vmax - delta)
    if not (math.isfinite(num) and math.isfinite(den)):
        big = max(abs(delta), abs(vmax))
        if math.isfinite(mu):
            big = max(big, abs(mu))
        # A power of two (exact) that brings the finite arguments below 1/4; arguments
        # already below 1 need none (and scaling them up could overflow).
        scale = math.ldexp(1.0, -math.frexp(big)[1] - 2) if big > 1.0 else 1.0
        num = mu * scale - (vmax * scale + delta * scale) / 2.0
        diff = vmax * scale - delta * scale
        if diff != 0.0:
            return (num / diff) / n
        den = 0.0
    if den != 0.0:
        return num / den
    if num > 0.0:
        return math.inf
    if num < 0.0:
        return -math.inf
    return 0.0


@jit(inline=True)
def logistic(z: float) -> float:
    """``1 / (1 + exp(z))`` without overflow, for any ``z`` (Eq. 1's sigmoid); in [0, 1]."""
    if z > 0.0:
        ez = math.exp(-z)
        return ez / (1.0 + ez)
    if z == 0.0:
        return 0.5
    return 1.0 / (1.0 + math.exp(z))


@jit(inline=True)
def predictability_exponent(error: float, s: float) -> float:
    """The exponent of Eq. 4, ``D^2 / S`` (``E_P = exp(-D^2 / S)``); ``inf`` on overflow."""
    return (error * error) / s


@jit(inline=True)
def no_input_exponent(d: float, k: float) -> float:
    """The exponent of Eq. 7, ``d / k`` (``E_T = exp(-d / k)``)."""
    return d / k


@jit(inline=True)
def combine_indicators(e_m: float, e_p: float, e_t: float) -> tuple[float, int]:
    """Eqs. 9-11: the geometric mean of the indicators below 0.5, and their number ``m``.

    Returns:
        ``(E, m)``; ``E = 0.5`` when ``m = 0``, and 0 when an indicator is exactly 0.
    """
    m = 0
    log_sum = 0.0
    for v in (e_m, e_p, e_t):
        if v < DANGER_THRESHOLD:  # Eq. 10
            m += 1
            log_sum += math.log(v) if v > 0.0 else -math.inf
    if m == 0:
        return NEUTRAL_EVALUATION, 0
    return math.exp(log_sum / m), m  # Eq. 9 with Eq. 11's m


@jit
def indicators_many(
    kind: int,
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    d: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:
    """Eqs. 1, 4 or 7 elementwise over flat arrays, into ``out``.

    ``kind`` 0: Eq. 1 with ``a..d`` = mu, delta, max, N; 1: Eq. 4 with ``a, b`` = D, S;
    2: Eq. 7 with ``a, b`` = d, k (``c`` and ``d`` unused).
    """
    for i in range(out.shape[0]):
        if kind == 0:
            out[i] = logistic(magnitude_exponent(a[i], b[i], c[i], d[i]))
        elif kind == 1:
            out[i] = math.exp(-predictability_exponent(a[i], b[i]))
        else:
            out[i] = math.exp(-no_input_exponent(a[i], b[i]))


@jit
def combine_many(
    e_m: NDArray[np.float64],
    e_p: NDArray[np.float64],
    e_t: NDArray[np.float64],
    e: NDArray[np.float64],
    m: NDArray[np.int64],
) -> None:
    """:func:`combine_indicators` elementwise over flat arrays, into ``e`` and ``m``."""
    for i in range(e.shape[0]):
        e[i], m[i] = combine_indicators(e_m[i], e_p[i], e_t[i])


# ---------------------------------------------------------------------- public functions


def _real(name: str, value: ArrayLike, owner: str) -> FloatArray:
    """``value`` as float64, refusing non-real values (complex, bool, strings, dates, None).

    A ``longdouble`` beyond float64's range becomes ``inf`` without a warning: the limit
    where infinities are accepted, refused as not finite elsewhere.
    """
    return real_array(value, f"{owner}: {name}", None)


def _shaped(owner: str, named: dict[str, FloatArray]) -> list[FloatArray]:
    """The arguments broadcast to one shape; naming the first that does not broadcast."""
    shape: tuple[int, ...] = ()
    seen: list[str] = []
    for name, array in named.items():
        try:
            shape = np.broadcast_shapes(shape, array.shape)
        except ValueError:
            raise SensorInputError(
                f"{owner}: {name} has shape {array.shape}, which does not broadcast with the "
                f"shape {shape} of {', '.join(seen)}"
            ) from None
        seen.append(name)
    return [np.broadcast_to(a, shape) for a in named.values()]


def _no_nan(name: str, array: FloatArray, owner: str) -> None:
    if np.isnan(array).any():
        raise SensorInputError(f"{owner}: {name} contains NaN; pass numbers (inf is allowed)")


def _finite(name: str, array: FloatArray, owner: str) -> None:
    if not np.isfinite(array).all():
        raise SensorInputError(f"{owner}: {name} must be finite, got {array[~np.isfinite(array)]}")


def _constant(name: str, array: FloatArray, owner: str) -> None:
    if not (np.isfinite(array) & (array > 0)).all():
        bad = array[~(np.isfinite(array) & (array > 0))].ravel()[0]
        raise config_error(owner, name, f"{name} must be finite and > 0, got {bad!r}")


def _apply(kind: int, owner: str, named: dict[str, FloatArray]) -> FloatArray:
    shaped = _shaped(owner, named)
    shape = shaped[0].shape
    flat = [np.ascontiguousarray(a, dtype=np.float64).reshape(-1) for a in shaped]
    while len(flat) < 4:
        flat.append(flat[0])
    out = np.empty(flat[0].shape[0])
    indicators_many(kind, flat[0], flat[1], flat[2], flat[3], out)
    return out.reshape(shape)


def magnitude(mu: ArrayLike, delta: ArrayLike, max_value: ArrayLike, n: ArrayLike) -> FloatArray:
    """Evaluation of the magnitude of input, Eq. 1.

    ``E_M = 1 / (1 + exp((mu - (max + delta) / 2) / (n * (max - delta))))``

    Args:
        mu: Mean of the action's inputs so far (Eq. 2), sensor units; not NaN.
        delta: Adaptive threshold (Eq. 3), sensor units; finite.
        max_value: The sensor's maximum input value ``max_i``, sensor units; finite.
        n: Steepness constant ``N_i``, dimensionless; finite and > 0.

    Returns:
        ``E_M`` in ``[0, 1]``, broadcast shape of the arguments. Where ``delta == max``
        the sigmoid degenerates to a step at ``mu = max`` (0.5 exactly on the step).

    Raises:
        SensorInputError: If ``mu`` is NaN or ``delta`` / ``max_value`` is not finite.
        ConfigError: If ``n`` is not finite and > 0.
    """
    owner = "magnitude"
    mu_a, delta_a = _real("mu", mu, owner), _real("delta", delta, owner)
    max_a, n_a = _real("max_value", max_value, owner), _real("n", n, owner)
    _no_nan("mu", mu_a, owner)
    _finite("delta", delta_a, owner)
    _finite("max_value", max_a, owner)
    _constant("n", n_a, owner)
    return _apply(_MAGNITUDE, owner, {"mu": mu_a, "delta": delta_a, "max_value": max_a, "n": n_a})


def predictability(error: ArrayLike, s: ArrayLike) -> FloatArray:
    """Evaluation of the predictability of input, Eq. 4.

    ``E_P = exp(-D^2 / S)``

    Args:
        error: Prediction error ``D_i = |input - f_i|`` (Eq. 5), sensor units; not NaN.
        s: Tolerance constant ``S_i``, squared sensor units; finite and > 0.

    Returns:
        ``E_P`` in ``[0, 1]``, broadcast shape of the arguments.

    Raises:
        SensorInputError: If ``error`` is NaN.
        ConfigError: If ``s`` is not finite and > 0.
    """
    owner = "predictability"
    d, s_a = _real("error", error, owner), _real("s", s, owner)
    _no_nan("error", d, owner)
    _constant("s", s_a, owner)
    return _apply(_PREDICTABILITY, owner, {"error": d, "s": s_a})


def no_input(d: ArrayLike, k: ArrayLike) -> FloatArray:
    """Evaluation of the time with no input, Eq. 7.

    ``E_T = exp(-d / k)``

    Args:
        d: No-input counter ``d_i`` (Eq. 8), in inputs; >= 0 (inf allowed).
        k: Time constant ``k_i``, in inputs; finite and > 0.

    Returns:
        ``E_T`` in ``[0, 1]``, broadcast shape of the arguments.

    Raises:
        SensorInputError: If ``d`` is NaN or negative.
        ConfigError: If ``k`` is not finite and > 0.
    """
    owner = "no_input"
    d_a, k_a = _real("d", d, owner), _real("k", k, owner)
    _no_nan("d", d_a, owner)
    if (d_a < 0).any():
        raise SensorInputError(f"{owner}: d counts zero inputs and must be >= 0, got {d_a.min()}")
    _constant("k", k_a, owner)
    return _apply(_NO_INPUT, owner, {"d": d_a, "k": k_a})


def combine(e_m: ArrayLike, e_p: ArrayLike, e_t: ArrayLike) -> FloatArray:
    """Sensor evaluation from its three indicators, Eqs. 9-11.

    The weighted geometric mean of the indicators that are below 0.5 (weights of Eq. 10,
    root of degree ``m`` of Eq. 11), or 0.5 when none is (``m = 0``).

    Args:
        e_m: Magnitude indicator ``E_M`` (Eq. 1), in ``[0, 1]``.
        e_p: Predictability indicator ``E_P`` (Eq. 4), in ``[0, 1]``.
        e_t: No-input indicator ``E_T`` (Eq. 7), in ``[0, 1]``.

    Returns:
        The sensor evaluation ``E_i`` in ``[0, 1]``, of the broadcast shape of the arguments.

    Raises:
        SensorInputError: If an indicator is NaN or outside ``[0, 1]``.
    """
    return combine_with_count(e_m, e_p, e_t)[0]


def combine_with_count(
    e_m: ArrayLike, e_p: ArrayLike, e_t: ArrayLike
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Eqs. 9-11 as :func:`combine`, also returning ``m`` (Eq. 11).

    Returns:
        ``(E, m)``: the sensor evaluation and the number of indicators below 0.5; a sensor
        whose ``m`` is 0 at every input of an action is left out of the integration.
    """
    arrays = {}
    for name, value in (("e_m", e_m), ("e_p", e_p), ("e_t", e_t)):
        array = _real(name, value, "combine")
        if not ((array >= 0.0) & (array <= 1.0)).all():
            raise SensorInputError(f"combine: {name} must lie in [0, 1] (NaN is not allowed)")
        arrays[name] = array
    shaped = _shaped("combine", arrays)
    flat = [np.ascontiguousarray(a).reshape(-1) for a in shaped]
    e = np.empty(flat[0].shape[0])
    m = np.empty(flat[0].shape[0], dtype=np.int64)
    combine_many(flat[0], flat[1], flat[2], e, m)
    return e.reshape(shaped[0].shape), m.reshape(shaped[0].shape)
