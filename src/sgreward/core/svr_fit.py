"""Fitting the epsilon-SVR of Eqs. 5-6 without scikit-learn's per-call overhead.

``sklearn.svm.SVR.fit`` spends most of its ~0.6 ms on input validation for the paper's tiny
problems (95 samples of 5 features). :func:`fit_rbf_svr` runs the compiled transcription of
libsvm's solver in :mod:`sgreward.core.svr` instead, with ``SVR``'s defaults (``tol = 1e-3``,
shrinking) and ``gamma="scale"`` computed as scikit-learn computes it; the tests compare it
with ``SVR`` on 400 problems (``tests/test_engines.py``). The compiled experiment loop
calls the same :func:`fit_rbf_svr_stream`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sgreward._jit import jit
from sgreward._types import FloatArray
from sgreward.core.svr import solve_epsilon_svr

__all__ = [
    "SCALE",
    "SVRModel",
    "fit_rbf_svr",
    "fit_rbf_svr_compiled",
    "fit_rbf_svr_stream",
    "scale_gamma",
]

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


@jit
def fit_rbf_svr_compiled(
    x: NDArray[np.float64], target: NDArray[np.float64], c: float, epsilon: float, gamma: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """``SVR(kernel="rbf", C=c, epsilon=epsilon, gamma=gamma).fit(x, target)``, compiled.

    Returns:
        ``(support_vectors (n_sv, L), dual_coef (n_sv,), intercept)`` as scikit-learn
        orders them (support vectors in sample order).
    """
    coef, rho, _ = solve_epsilon_svr(x, target, c, epsilon, gamma)
    n_sv = 0
    for k in range(coef.shape[0]):
        if coef[k] != 0.0:
            n_sv += 1
    sv = np.empty((n_sv, x.shape[1]))
    dual = np.empty(n_sv)
    q = 0
    for k in range(coef.shape[0]):
        if coef[k] != 0.0:
            sv[q] = x[k]
            dual[q] = coef[k]
            q += 1
    return sv, dual, -rho


@jit
def fit_rbf_svr_stream(
    stream: NDArray[np.float64], window: int, c: float, epsilon: float, gamma: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], float, float]:
    """Eqs. 5-6's fit: the SVR on the (window, next input) pairs of a stream.

    Args:
        stream: Range-scaled inputs, oldest first, shape ``(n,)`` with ``n > window``.
        window: ``L``; pair ``r`` is ``(stream[r : r + L], stream[r + L])``.
        c: ``C``.
        epsilon: Tube width.
        gamma: RBF coefficient (> 0), or :data:`SCALE` for ``1 / (L var(X))``.

    Returns:
        ``(support_vectors (n_sv, L), dual_coef (n_sv,), intercept, gamma)``.
    """
    n_pairs = stream.shape[0] - window
    feats = np.empty((n_pairs, window))
    for r in range(n_pairs):
        feats[r] = stream[r : r + window]
    target = stream[window:].copy()
    g = scale_gamma(feats) if gamma == SCALE else gamma
    sv, coef, intercept = fit_rbf_svr_compiled(feats, target, c, epsilon, g)
    return sv, coef, intercept, g


def fit_rbf_svr(
    stream: FloatArray, window: int, c: float, epsilon: float, gamma: float | str
) -> SVRModel:
    """``SVR(kernel="rbf", C=c, epsilon=epsilon, gamma=gamma)`` on a stream's training pairs.

    Args:
        stream: Range-scaled inputs, oldest first, shape ``(n,)`` with ``n > window``; the
            pairs are those of :func:`sgreward.core.predictors.training_pairs`.
        window: ``L``.
        c: Regularisation ``C``.
        epsilon: Tube width.
        gamma: RBF coefficient or ``"scale"``.

    Returns:
        ``(support_vectors (n_sv, L), dual_coef (n_sv,), intercept, gamma)``.
    """
    sv, coef, intercept, g = fit_rbf_svr_stream(
        np.ascontiguousarray(stream, dtype=np.float64),
        int(window),
        float(c),
        float(epsilon),
        SCALE if gamma == "scale" else float(gamma),
    )
    return sv, coef, float(intercept), float(g)
