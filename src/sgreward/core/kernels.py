"""Compiled inner loops of the fast engine (numba).

One pass over a block of one sensor's inputs runs the recurrences of Eqs. 2, 3, 8 and 12
and the indicators of Eqs. 1, 4, 7, 9-11 input by input, in the order of the paper's
per-input definition, so a block of ``n`` inputs and ``n`` blocks of one input give
bit-identical results. Predictions (Eq. 6) are computed beforehand, since they depend
only on the inputs; :func:`rbf_predict` evaluates the SVR's RBF expansion row by row.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = [
    "TRACE_FIELDS",
    "combine_indicators",
    "combine_many",
    "indicators_many",
    "log_integration",
    "log_integration_row",
    "logistic",
    "magnitude_exponent",
    "no_input_exponent",
    "predictability_exponent",
    "rbf_predict",
    "rbf_predict_stream",
    "sensor_pass",
    "weighted_average",
    "weighted_average_row",
]

#: An exponent below this gives ``exp(-x) > 0.50002``, no danger (0.6931 < ln 2).
_BELOW_LN2 = 0.6931

#: Rows of the trace array filled by :func:`sensor_pass`.
TRACE_FIELDS = ("mu", "threshold", "prediction", "e_m", "e_p", "e_t", "e", "m", "m_e")


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
def logistic(z: float) -> float:
    """``1 / (1 + exp(z))`` without overflow, for any ``z`` (Eq. 1's sigmoid); in [0, 1]."""
    if z > 0.0:
        ez = math.exp(-z)
        return ez / (1.0 + ez)
    if z == 0.0:
        return 0.5
    return 1.0 / (1.0 + math.exp(z))


@njit(cache=True, nogil=True)
def predictability_exponent(error: float, s: float) -> float:
    """The exponent of Eq. 4, ``D^2 / S`` (``E_P = exp(-D^2 / S)``); ``inf`` on overflow."""
    return (error * error) / s


@njit(cache=True, nogil=True)
def no_input_exponent(d: float, k: float) -> float:
    """The exponent of Eq. 7, ``d / k`` (``E_T = exp(-d / k)``)."""
    return d / k


@njit(cache=True, nogil=True)
def combine_indicators(e_m: float, e_p: float, e_t: float) -> tuple[float, int]:
    """Eqs. 9-11: the geometric mean of the indicators below 0.5, and their number ``m``.

    Returns:
        ``(E, m)``; ``E = 0.5`` when ``m = 0``, and 0 when an indicator is exactly 0.
    """
    m = 0
    log_sum = 0.0
    for v in (e_m, e_p, e_t):
        if v < 0.5:  # Eq. 10
            m += 1
            log_sum += math.log(v) if v > 0.0 else -math.inf
    if m == 0:
        return 0.5, 0
    return math.exp(log_sum / m), m  # Eq. 9 with Eq. 11's m


@njit(cache=True, nogil=True)
def sensor_pass(
    x: NDArray[np.float64],
    prediction: NDArray[np.float64],
    total: float,
    count: int,
    m_e: float,
    delta: float,
    d: float,
    vmax: float,
    n: float,
    beta: float,
    s: float,
    k: float,
    gamma_t: float,
    gamma_e: float,
    trace: NDArray[np.float64],
) -> tuple[float, int, float, float, float, bool]:
    """Eqs. 1-12 over one sensor's block, input by input.

    Args:
        x: Inputs, shape ``(n_inputs,)``, sensor units, finite and within the sensor's range.
        prediction: Eq. 6's prediction of each input, NaN where none (then ``E_P = 1``).
        total: Sum of the action's inputs before the block (Eq. 2).
        count: Number of the action's inputs before the block (Eq. 2).
        m_e: ``M_E`` before the block (Eq. 12).
        delta: Threshold before the block (Eq. 3).
        d: No-input counter before the block (Eq. 8).
        vmax: ``max_i`` (Eq. 1).
        n: ``N_i`` (Eq. 1).
        beta: ``beta_i`` (Eq. 3).
        s: ``S_i`` (Eq. 4).
        k: ``k_i`` (Eq. 7).
        gamma_t: Attenuation ``gamma_i`` (Eq. 8).
        gamma_e: Discount rate of Eq. 12.
        trace: Output, shape ``(9, n_inputs)`` (rows :data:`TRACE_FIELDS`) or ``(9, 0)``.

    Returns:
        ``(total, count, m_e, delta, d, active)`` after the block.
    """
    active = False
    keep = trace.shape[1] > 0
    for j in range(x.shape[0]):
        xj = x[j]
        total += xj  # Eq. 2
        count += 1
        mu = total / count
        z = magnitude_exponent(mu, delta, vmax, n)  # Eq. 1
        # An indicator of 0.5 or more has weight 0 in Eqs. 9-11, so unless it is traced its
        # value is not needed: where it is certainly >= 0.5 (z <= 0 in Eq. 1; an exponent
        # below 0.6931 < ln 2 in Eqs. 4 and 7) the exp is skipped and 1.0 stands in.
        e_m = logistic(z) if (z > 0.0 or keep) else 1.0
        threshold = delta
        delta = delta + beta * (mu - delta)  # Eq. 3
        p = prediction[j]
        e_p = 1.0
        if not math.isnan(p):
            q = predictability_exponent(xj - p, s)  # Eqs. 4-5
            if keep or q >= _BELOW_LN2:
                e_p = math.exp(-q)
        d = d + 1.0 if xj == 0.0 else gamma_t * d  # Eq. 8
        r = no_input_exponent(d, k)
        e_t = math.exp(-r) if (keep or r >= _BELOW_LN2) else 1.0  # Eq. 7
        e, m = combine_indicators(e_m, e_p, e_t)  # Eqs. 9-11
        if m > 0:
            active = True
        m_e = m_e + gamma_e * (e - m_e)  # Eq. 12
        if keep:
            trace[0, j] = mu
            trace[1, j] = threshold
            trace[2, j] = p
            trace[3, j] = e_m
            trace[4, j] = e_p
            trace[5, j] = e_t
            trace[6, j] = e
            trace[7, j] = m
            trace[8, j] = m_e
    return total, count, m_e, delta, d, active


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
def rbf_predict(
    windows: NDArray[np.float64],
    sv: NDArray[np.float64],
    coef: NDArray[np.float64],
    intercept: float,
    gamma: float,
) -> NDArray[np.float64]:
    """Eq. 6 with an RBF kernel: ``sum_k coef_k exp(-gamma |w - sv_k|^2) + b`` per row.

    Args:
        windows: Shape ``(n, L)``.
        sv: Support vectors, shape ``(n_sv, L)``.
        coef: Dual coefficients, shape ``(n_sv,)``.
        intercept: ``b``.
        gamma: The RBF coefficient.

    Returns:
        Predictions, shape ``(n,)``; each row is computed independently of the others.
    """
    out = np.empty(windows.shape[0])
    for i in range(windows.shape[0]):
        acc = 0.0
        for q in range(sv.shape[0]):
            dist = 0.0
            for col in range(sv.shape[1]):
                t = windows[i, col] - sv[q, col]
                dist += t * t
            acc += coef[q] * math.exp(-gamma * dist)
        out[i] = acc + intercept
    return out


@njit(cache=True, nogil=True)
def rbf_predict_stream(
    stream: NDArray[np.float64],
    window: int,
    lo: float,
    span: float,
    sv: NDArray[np.float64],
    coef: NDArray[np.float64],
    intercept: float,
    gamma: float,
    out: NDArray[np.float64],
    first: int,
) -> None:
    """:func:`rbf_predict` over every window of a raw stream, scaling on the fly.

    Writes ``out[first + i] = lo + span * f((stream[i : i + L] - lo) / span)``: the same
    operations, in the same order, as scaling the windows and calling :func:`rbf_predict`.

    Args:
        stream: Raw inputs, shape ``(n,)``; window ``i`` is ``stream[i : i + L]``.
        window: ``L``.
        lo: The sensor's minimum (scaling offset).
        span: The sensor's range (scaling factor).
        sv: Support vectors, shape ``(n_sv, L)``, scaled units.
        coef: Dual coefficients, shape ``(n_sv,)``.
        intercept: ``b``.
        gamma: The RBF coefficient.
        out: Predictions, raw units, written from index ``first``.
        first: Index in ``out`` of window 0.
    """
    for i in range(stream.shape[0] - window + 1):
        if i > 0:  # a window equal to the one before has the same prediction (same ops)
            same = True
            for col in range(window):
                if stream[i + col] != stream[i - 1 + col]:
                    same = False
                    break
            if same:
                out[first + i] = out[first + i - 1]
                continue
        acc = 0.0
        for q in range(sv.shape[0]):
            dist = 0.0
            for col in range(window):
                t = (stream[i + col] - lo) / span - sv[q, col]
                dist += t * t
            acc += coef[q] * math.exp(-gamma * dist)
        out[first + i] = lo + span * (acc + intercept)


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
def log_integration(
    ev: NDArray[np.float64], mask: NDArray[np.bool_], rho: float
) -> NDArray[np.float64]:
    """:func:`log_integration_row` over the rows of ``(m, n_sensors)`` arrays -> ``(m,)``."""
    out = np.empty(ev.shape[0])
    for r in range(ev.shape[0]):
        out[r] = log_integration_row(ev[r], mask[r], rho)
    return out


@njit(cache=True, nogil=True)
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
