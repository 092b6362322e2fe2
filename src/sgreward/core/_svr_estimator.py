"""Fitting the epsilon-SVR of Eqs. 5-6 without scikit-learn's per-call overhead.

``sklearn.svm.SVR.fit`` spends most of its ~0.6 ms on input validation for the paper's tiny
problems (95 samples of 5 features). :func:`fit_rbf_svr` runs the compiled transcription of
libsvm's solver in :mod:`sgreward.core._svr_solver` instead, with ``SVR``'s defaults
(``tol = 1e-3``, shrinking) and ``gamma="scale"`` computed as scikit-learn computes it; the
tests compare it with ``SVR`` on 400 problems (``tests/engines/test_engines.py``).
:func:`fit_svr_stream` is the fit every engine path runs (the generator step of
:mod:`sgreward.core.state`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sgreward._jit import jit
from sgreward._types import FloatArray
from sgreward.core._svr_solver import solve_epsilon_svr

__all__ = ["SCALE", "SVRModel", "fit_rbf_svr", "fit_svr_stream", "scale_gamma"]

#: ``gamma`` argument of :func:`fit_rbf_svr_stream` meaning scikit-learn's ``"scale"``.
SCALE = -1.0

SVRModel = tuple[FloatArray, FloatArray, float, float]


@jit
def _block_sum(a: NDArray[np.float64], start: int, n: int) -> float:
    """NumPy's ``pairwise_sum_DOUBLE`` for ``n <= 128`` (eight accumulators)."""
    if n < 8:
        res = 0.0
        for i in range(start, start + n):
            res += a[i]
        return res
    r = np.empty(8)
    for k in range(8):
        r[k] = a[start + k]
    i = 8
    while i < n - (n % 8):
        for k in range(8):
            r[k] += a[start + i + k]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[start + i]
        i += 1
    return float(res)


@jit
def _pairwise_sum(a: NDArray[np.float64]) -> float:
    """NumPy's pairwise summation of ``a``, as ``np.add.reduce`` does it.

    Blocks of up to 128 are summed by :func:`_block_sum`; larger ranges split at
    ``n2 = n // 2 - (n // 2) % 8`` and add their halves' sums. Written with an explicit
    stack because numba cannot cache recursive functions.
    """
    starts = np.empty(64, dtype=np.int64)
    sizes = np.empty(64, dtype=np.int64)
    stages = np.zeros(64, dtype=np.int64)
    left = np.empty(64)
    top = 0
    starts[0], sizes[0], stages[0] = 0, a.shape[0], 0
    result = 0.0
    while top >= 0:
        n = sizes[top]
        half = n // 2 - (n // 2) % 8
        if n <= 128 or stages[top] == 2:
            value = _block_sum(a, starts[top], n) if n <= 128 else left[top] + result
            top -= 1
            if top >= 0 and stages[top] == 1:
                left[top] = value
            result = value
            continue
        stages[top] += 1
        child_start = starts[top] if stages[top] == 1 else starts[top] + half
        child_size = half if stages[top] == 1 else n - half
        top += 1
        starts[top], sizes[top], stages[top] = child_start, child_size, 0
    return result


@jit
def scale_gamma(x: NDArray[np.float64]) -> float:
    """scikit-learn's ``gamma="scale"``: ``1 / (L var(X))``, 1 if the variance is 0.

    ``var`` follows ``numpy.var`` operation by operation (pairwise sums), so the result
    is the one scikit-learn computes (tested bit for bit).
    """
    flat = np.ascontiguousarray(x).reshape(-1)
    m = flat.shape[0]
    mean = _pairwise_sum(flat) / m
    dev = np.empty(m)
    for k in range(m):
        t = flat[k] - mean
        dev[k] = t * t
    var = _pairwise_sum(dev) / m
    return float(1.0 / (x.shape[1] * var)) if var != 0.0 else 1.0


@jit(inline=True)
def fit_svr_stream(
    scaled: NDArray[np.float64],
    window: int,
    c: float,
    epsilon: float,
    gamma: float,
    coef: NDArray[np.float64],
    index: NDArray[np.int64],
) -> tuple[float, float, int]:
    """Eqs. 5-6's fit: the epsilon-SVR on the (window, next input) pairs of a stream.

    Pair ``r`` is ``(scaled[r : r + L], scaled[r + L])``, so the support vectors are windows
    of the stream itself: a fit is their pair indices and dual coefficients.

    Args:
        scaled: Inputs in the predictor's units, oldest first, shape ``(n,)``, ``n > L``.
        window: ``L``.
        c: ``C``.
        epsilon: Tube width.
        gamma: RBF coefficient (> 0), or :data:`SCALE` for ``1 / (L var(X))``.
        coef: Output: the support vectors' dual coefficients, in sample order.
        index: Output: the support vectors' pair indices, in sample order.

    Returns:
        ``(intercept, gamma, n_sv)``.
    """
    n_pairs = scaled.shape[0] - window
    feats = np.empty((n_pairs, window))
    for r in range(n_pairs):  # element by element: a slice copy compiles a shape check
        for col in range(window):
            feats[r, col] = scaled[r + col]
    target = scaled[window:].copy()
    g = scale_gamma(feats) if gamma == SCALE else gamma
    dual, rho, _ = solve_epsilon_svr(feats, target, c, epsilon, g)
    n_sv = 0
    for r in range(n_pairs):
        if dual[r] != 0.0:
            coef[n_sv] = dual[r]
            index[n_sv] = r
            n_sv += 1
    return -rho, g, n_sv


def fit_rbf_svr(
    stream: FloatArray, window: int, c: float, epsilon: float, gamma: float | str
) -> SVRModel:
    """``SVR(kernel="rbf", C=c, epsilon=epsilon, gamma=gamma)`` on a stream's training pairs.

    Args:
        stream: Inputs, oldest first, shape ``(n,)`` with ``n > window``; the pairs are
            those of :func:`sgreward.core.predictors.training_pairs`.
        window: ``L``.
        c: Regularisation ``C``.
        epsilon: Tube width.
        gamma: RBF coefficient or ``"scale"``.

    Returns:
        ``(support_vectors (n_sv, L), dual_coef (n_sv,), intercept, gamma)``, as
        scikit-learn orders them (support vectors in sample order).
    """
    x = np.ascontiguousarray(stream, dtype=np.float64)
    coef = np.zeros(x.shape[0] - window)
    index = np.zeros(x.shape[0] - window, dtype=np.int64)
    g_arg = SCALE if gamma == "scale" else float(gamma)
    b, g, n_sv = fit_svr_stream(x, int(window), float(c), float(epsilon), g_arg, coef, index)
    windows = np.lib.stride_tricks.sliding_window_view(x[:-1], window)
    return windows[index[:n_sv]].copy(), coef[:n_sv].copy(), float(b), float(g)
