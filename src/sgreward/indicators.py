"""Evaluation indicators (section 2.2, Eqs. 1, 4, 7) and their combination (Eqs. 9-11).

All functions broadcast over numpy arrays, return ``float64`` arrays (0-d for scalar
input), lie in ``[0, 1]`` for any finite or infinite input and never emit floating-point
warnings: the sigmoid of Eq. 1 is evaluated with :func:`scipy.special.expit`, and
overflowing intermediates are allowed to saturate to ``inf``, which the exponentials map
to the correct limit (0 or 1).

Every indicator targets displeasure: a value below 0.5 indicates danger.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import expit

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

FloatArray = NDArray[np.float64]


def magnitude(mu: ArrayLike, delta: ArrayLike, max_value: ArrayLike, n: ArrayLike) -> FloatArray:
    """Evaluation of the magnitude of input, Eq. 1.

    ``E_M = 1 / (1 + exp((mu - (max + delta) / 2) / (n * (max - delta))))``

    Args:
        mu: Mean of the action's inputs so far (Eq. 2), sensor units.
        delta: Adaptive threshold (Eq. 3), sensor units.
        max_value: The sensor's maximum input value ``max_i``, sensor units.
        n: Steepness constant ``N_i`` (> 0), dimensionless.

    Returns:
        ``E_M`` in ``[0, 1]``, broadcast shape of the arguments. Where ``delta == max``
        the sigmoid degenerates to a step at ``mu = max`` (0.5 exactly on the step).
    """
    mu_a = np.asarray(mu, dtype=np.float64)
    delta_a = np.asarray(delta, dtype=np.float64)
    max_a = np.asarray(max_value, dtype=np.float64)
    n_a = np.asarray(n, dtype=np.float64)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        num = mu_a - (max_a + delta_a) / 2.0
        den = n_a * (max_a - delta_a)
        z = num / den
        # 0/0 (mu exactly on a degenerate step) is the sigmoid's midpoint.
        z = np.where(np.isnan(z) & (num == 0), 0.0, z)
        out = expit(-z)
    return np.asarray(out, dtype=np.float64)


def predictability(error: ArrayLike, s: ArrayLike) -> FloatArray:
    """Evaluation of the predictability of input, Eq. 4.

    ``E_P = exp(-D^2 / S)``

    Args:
        error: Prediction error ``D_i = |input - f_i|`` (Eq. 5), sensor units.
        s: Tolerance constant ``S_i`` (> 0), squared sensor units.

    Returns:
        ``E_P`` in ``[0, 1]``, broadcast shape of the arguments.
    """
    d = np.asarray(error, dtype=np.float64)
    s_a = np.asarray(s, dtype=np.float64)
    with np.errstate(over="ignore"):
        out = np.exp(-(d * d) / s_a)
    return np.asarray(out, dtype=np.float64)


def no_input(d: ArrayLike, k: ArrayLike) -> FloatArray:
    """Evaluation of the time with no input, Eq. 7.

    ``E_T = exp(-d / k)``

    Args:
        d: No-input counter ``d_i`` (Eq. 8), >= 0, in inputs.
        k: Time constant ``k_i`` (> 0), in inputs.

    Returns:
        ``E_T`` in ``[0, 1]``, broadcast shape of the arguments.
    """
    d_a = np.asarray(d, dtype=np.float64)
    k_a = np.asarray(k, dtype=np.float64)
    with np.errstate(over="ignore"):
        out = np.exp(-np.maximum(d_a, 0.0) / k_a)
    return np.asarray(out, dtype=np.float64)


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
    arrays = np.broadcast_arrays(*(np.asarray(e, dtype=np.float64) for e in (e_m, e_p, e_t)))
    stack = np.stack(arrays)
    weights = stack < DANGER_THRESHOLD
    m = weights.sum(axis=0)
    with np.errstate(divide="ignore"):
        logs = np.where(weights, np.log(np.where(weights, stack, 1.0)), 0.0)
    mean_log = logs.sum(axis=0) / np.maximum(m, 1)
    e = np.where(m > 0, np.exp(mean_log), NEUTRAL_EVALUATION)
    return np.asarray(e, dtype=np.float64), m.astype(np.int64)
