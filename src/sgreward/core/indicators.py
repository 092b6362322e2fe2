"""Evaluation indicators (section 2.2, Eqs. 1, 4, 7) and their combination (Eqs. 9-11).

The public functions broadcast over numpy arrays and return ``float64`` arrays (0-d for
scalar input). Each wraps the compiled scalar kernel that the generator's per-sensor pass
runs (:mod:`sgreward.core.kernels`), so there is one implementation of every equation.

Contract: every result lies in ``[0, 1]`` for every accepted argument, with no
floating-point warning and no NaN. Accepted are: any value but NaN for ``mu``, the error
``D`` and the counter ``d`` (infinities give the limits, e.g. ``E_M(mu = inf) = 0``);
finite ``delta`` and ``max``; finite constants ``N``, ``S``, ``k`` > 0; a counter
``d >= 0``. Anything else raises :class:`~sgreward.errors.SensorInputError` (a value) or
:class:`~sgreward.errors.ConfigError` (a constant), naming the argument.

Every indicator targets displeasure: a value below 0.5 indicates danger.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sgreward._types import FloatArray
from sgreward._validation import config_error
from sgreward.core.kernels import combine_many, indicators_many
from sgreward.errors import SensorInputError

__all__ = [
    "DANGER_THRESHOLD",
    "NEUTRAL_EVALUATION",
    "combine",
    "combine_with_count",
    "magnitude",
    "no_input",
    "predictability",
]

#: Indicators strictly below this value indicate danger (Eq. 10).
DANGER_THRESHOLD = 0.5
#: The sensor evaluation when no indicator indicates danger (Eq. 9, m = 0).
NEUTRAL_EVALUATION = 0.5

_MAGNITUDE, _PREDICTABILITY, _NO_INPUT = 0, 1, 2


def _real(name: str, value: ArrayLike, owner: str) -> FloatArray:
    """``value`` as float64, refusing non-real dtypes (complex, bool, strings, dates)."""
    array = np.asarray(value)
    if array.dtype.kind not in "iuf":
        raise SensorInputError(
            f"{owner}: {name} must be real numbers, got dtype {array.dtype}", sensor=None
        )
    return np.asarray(array, dtype=np.float64)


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


def _apply(kind: int, *arrays: FloatArray) -> FloatArray:
    shaped = np.broadcast_arrays(*arrays)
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
    return _apply(_MAGNITUDE, mu_a, delta_a, max_a, n_a)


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
    return _apply(_PREDICTABILITY, d, s_a)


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
    return _apply(_NO_INPUT, d_a, k_a)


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
    arrays = []
    for name, value in (("e_m", e_m), ("e_p", e_p), ("e_t", e_t)):
        array = _real(name, value, "combine")
        if not ((array >= 0.0) & (array <= 1.0)).all():
            raise SensorInputError(f"combine: {name} must lie in [0, 1] (NaN is not allowed)")
        arrays.append(array)
    shaped = np.broadcast_arrays(*arrays)
    flat = [np.ascontiguousarray(a).reshape(-1) for a in shaped]
    e = np.empty(flat[0].shape[0])
    m = np.empty(flat[0].shape[0], dtype=np.int64)
    combine_many(flat[0], flat[1], flat[2], e, m)
    return e.reshape(shaped[0].shape), m.reshape(shaped[0].shape)
