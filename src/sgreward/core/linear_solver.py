"""The linear predictor's fit: ridge normal equations on a stream's sliding windows (Eq. 6).

The linear autoregression ``f(w) = a^T w + b`` is fitted on the ``(window, next input)``
pairs of a stream by least squares with an L2 penalty ``ridge`` on ``a``:

``(X_c^T X_c + ridge I) a = X_c^T (y - mean(y))``, ``b = mean(y) - mean(X)^T a``,

where ``X_c`` holds the pairs' windows centred by column. The Gram matrix is built from
the stream's lagged products (no pair matrix, ``O(n L)``), and the ``L x L`` system is solved by
Cholesky; where it is singular (``ridge = 0`` on a constant or collinear stream) the
minimum-norm solution is taken instead, from a cyclic Jacobi eigen-decomposition with the
cut-off of LAPACK's ``gelsd`` (eigenvalues below ``eps * L * lambda_max`` count as 0).
Every operation is scalar and in a fixed order, so a fit is bit-identical wherever it runs
(no BLAS or LAPACK, whose results depend on the CPU's kernels).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sgreward._jit import jit

__all__ = ["fit_linear"]

_EPS = 2.220446049250313e-16
#: Sweeps of the Jacobi eigen-decomposition at most (it converges in fewer than 10 for the
#: matrices of a fit; the bound only makes it finite).
_MAX_SWEEPS = 60
#: Smallest Cholesky pivot, relative to the largest diagonal entry and ``L``.
_CHOLESKY_TOL = 1e-10


@jit
def _cholesky_solve(
    gram: NDArray[np.float64],
    rhs: NDArray[np.float64],
    out: NDArray[np.float64],
    chol: NDArray[np.float64],
) -> bool:
    """Solve ``gram x = rhs`` (symmetric, the upper triangle used) into ``out``.

    ``chol`` ``(L, L)`` is work space (its lower triangle gets the factor). Returns False,
    leaving ``out`` undefined, where a pivot is not clearly positive
    (``<= 1e-10 * L * max(diag)``): the matrix is singular or too close to it for
    Cholesky, and :func:`_min_norm_solve` takes over.
    """
    size = rhs.shape[0]
    top = 0.0
    for j in range(size):
        top = max(top, abs(gram[j, j]))
    tol = _CHOLESKY_TOL * size * top
    for j in range(size):
        pivot = gram[j, j]
        for k in range(j):
            pivot -= chol[j, k] * chol[j, k]
        if not pivot > tol:
            return False
        root = math.sqrt(pivot)
        chol[j, j] = root
        for i in range(j + 1, size):
            acc = gram[j, i]
            for k in range(j):
                acc -= chol[i, k] * chol[j, k]
            chol[i, j] = acc / root
    for i in range(size):  # L z = rhs
        acc = rhs[i]
        for k in range(i):
            acc -= chol[i, k] * out[k]
        out[i] = acc / chol[i, i]
    for i in range(size - 1, -1, -1):  # L^T x = z
        acc = out[i]
        for k in range(i + 1, size):
            acc -= chol[k, i] * out[k]
        out[i] = acc / chol[i, i]
    return True


@jit
def _min_norm_solve(
    gram: NDArray[np.float64], rhs: NDArray[np.float64], out: NDArray[np.float64]
) -> None:
    """The minimum-norm least-squares solution of ``gram x = rhs`` (symmetric PSD).

    Cyclic Jacobi rotations diagonalise ``gram`` (the upper triangle is read); ``x`` is
    ``sum_k (v_k . rhs / lambda_k) v_k`` over the eigenvalues above ``eps * L * lambda_max``.
    """
    size = rhs.shape[0]
    a = np.empty((size, size))
    for i in range(size):
        for j in range(size):
            a[i, j] = gram[min(i, j), max(i, j)]
    v = np.empty((size, size))  # the identity (np.eye would compile one more kernel)
    for i in range(size):
        for j in range(size):
            v[i, j] = 1.0 if i == j else 0.0
    for _ in range(_MAX_SWEEPS):
        off = 0.0
        scale = 0.0
        for i in range(size):
            scale += a[i, i] * a[i, i]
            for j in range(i + 1, size):
                off += a[i, j] * a[i, j]
        if off <= _EPS * _EPS * scale:
            break
        for p in range(size):
            for q in range(p + 1, size):
                if a[p, q] == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * a[p, q])
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(size):  # columns p, q
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(size):  # rows p, q
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(size):
                    vkp, vkq = v[k, p], v[k, q]
                    v[k, p] = c * vkp - s * vkq
                    v[k, q] = s * vkp + c * vkq
    top = 0.0
    for k in range(size):
        top = max(top, a[k, k])
    tol = _EPS * size * top
    for i in range(size):
        out[i] = 0.0
    for k in range(size):
        if not a[k, k] > tol:
            continue
        proj = 0.0
        for i in range(size):
            proj += v[i, k] * rhs[i]
        proj /= a[k, k]
        for i in range(size):
            out[i] += proj * v[i, k]


@jit
def _solve(
    gram: NDArray[np.float64],
    ridge: float,
    centre: float,
    shift: NDArray[np.float64],
    coef: NDArray[np.float64],
    work: NDArray[np.float64],
) -> float:
    """Solve the ridge system, ``coef[:L]`` <- ``a``; returns ``b``.

    ``gram`` ``(L, L + 1)``: the centred Gram matrix's upper triangle, then ``X_c^T y_c``;
    the pair columns' means are ``centre + shift`` (``shift[L]``: y's). ``work``: at least
    ``L + L^2`` entries of work space.
    """
    window = gram.shape[0]
    rhs = work[:window]
    chol = work[window : window + window * window].reshape((window, window))
    for i in range(window):
        gram[i, i] += ridge
        rhs[i] = gram[i, window]
    a = coef[:window]
    if not _cholesky_solve(gram, rhs, a, chol):
        _min_norm_solve(gram, rhs, a)
    intercept = float(centre + shift[window])  # mean(y) - mean(X)^T a
    for i in range(window):
        intercept -= (centre + shift[i]) * a[i]
    return intercept


@jit
def _lag_sum(c: NDArray[np.float64], lag: int, count: int) -> float:
    """``sum_{t < count} c[t] c[t + lag]``, in four interleaved partial sums (a fixed order)."""
    s0 = s1 = s2 = s3 = 0.0
    quads = count // 4
    for q in range(quads):
        t = 4 * q
        s0 += c[t] * c[t + lag]
        s1 += c[t + 1] * c[t + 1 + lag]
        s2 += c[t + 2] * c[t + 2 + lag]
        s3 += c[t + 3] * c[t + 3 + lag]
    for t in range(4 * quads, count):
        s0 += c[t] * c[t + lag]
    return (s0 + s1) + (s2 + s3)


@jit
def _sum(x: NDArray[np.float64], count: int) -> float:
    """``sum_{t < count} x[t]``, in four interleaved partial sums (a fixed order)."""
    s0 = s1 = s2 = s3 = 0.0
    quads = count // 4
    for q in range(quads):
        t = 4 * q
        s0 += x[t]
        s1 += x[t + 1]
        s2 += x[t + 2]
        s3 += x[t + 3]
    for t in range(4 * quads, count):
        s0 += x[t]
    return (s0 + s1) + (s2 + s3)


@jit
def fit_linear(
    scaled: NDArray[np.float64], window: int, ridge: float, coef: NDArray[np.float64]
) -> float:
    """Fit the linear predictor on the ``(window, next)`` pairs of ``scaled``.

    The centred Gram matrix is built from lagged products of the stream centred on its
    mean ``g``: with ``c = scaled - g`` and ``e_i`` the mean of ``c`` over column ``i`` of
    the pairs, ``sum_r (x_ri - mean_i)(x_rj - mean_j) = sum_r c_{r+i} c_{r+j} - n e_i e_j``;
    each lag's sum slides along the columns by adding and dropping one product. ``O(n L)``.

    Args:
        scaled: The stream, oldest first, shape ``(n,)`` with ``n > window``.
        window: ``L``.
        ridge: The L2 penalty on ``a`` (>= 0).
        coef: Output: ``coef[:L]`` gets ``a``.

    Returns:
        The intercept ``b``.
    """
    n = scaled.shape[0]
    n_pairs = n - window
    centre = _sum(scaled, n) / n
    c = np.empty(n)
    for t in range(n):
        c[t] = scaled[t] - centre
    shift = np.empty(window + 1)  # e_i: column i's mean of c; the last column is y's
    run = _sum(c, n_pairs)
    for i in range(window + 1):
        shift[i] = run / n_pairs
        if i < window:
            run += c[i + n_pairs] - c[i]
    gram = np.empty((window, window + 1))  # upper triangle, then X_c^T y_c in column L
    for lag in range(window + 1):
        run = _lag_sum(c, lag, n_pairs)
        last = window - lag  # the last column i with i + lag <= L
        for i in range(last + 1):
            if i < window:
                gram[i, i + lag] = run - n_pairs * shift[i] * shift[i + lag]
            if i < last:
                run += c[i + n_pairs] * c[i + n_pairs + lag] - c[i] * c[i + lag]
    return _solve(gram, ridge, centre, shift, coef, np.empty(window + window * window))


# ---------------------------------------------------------------------- running sums
# A sensor's running sums over its history (one row of ``GeneratorState.lin``):
# ``[r, sum_t c_t, T_0 .. T_L]`` with ``c_t = scaled_t - r`` and ``T_d = sum_t c_t c_{t+d}``
# over the history's lag-``d`` products. ``r`` is the history's mean at the last refresh.
_REF, _SUM, _LAGS = 0, 1, 2


@jit
def sums_about(
    scaled: NDArray[np.float64], ref: float, window: int, sums: NDArray[np.float64]
) -> None:
    """The running sums of the scaled history ``(n,)``, exactly, centred on ``ref``."""
    n = scaled.shape[0]
    for k in range(sums.shape[0]):
        sums[k] = 0.0
    sums[_REF] = ref
    if n == 0:
        return
    c = np.empty(n)
    for t in range(n):
        c[t] = scaled[t] - ref
    sums[_SUM] = _sum(c, n)
    for lag in range(min(window, n - 1) + 1):
        sums[_LAGS + lag] = _lag_sum(c, lag, n - lag)


@jit
def refresh_sums(scaled: NDArray[np.float64], window: int, sums: NDArray[np.float64]) -> None:
    """Recompute ``sums`` exactly from the scaled history ``(n,)``, centred on its mean."""
    n = scaled.shape[0]
    sums_about(scaled, _sum(scaled, n) / n if n else 0.0, window, sums)


@jit(inline=True)
def _at(
    hist: NDArray[np.float64], n: int, x: NDArray[np.float64], t: int, lo: float, span: float
) -> float:
    """Entry ``t`` of the raw stream ``(hist[:n], x)``, scaled as ``(v - lo) / span``."""
    raw: float = hist[t] if t < n else x[t - n]
    return (raw - lo) / span


@jit(inline=True)
def _push(
    hist: NDArray[np.float64], n: int, x: NDArray[np.float64], lo: float, span: float,
    start: int, new: int, window: int, sums: NDArray[np.float64],
) -> None:  # fmt: skip
    """:func:`push_sums` on the stream ``(hist[:n], x)`` scaled as ``(v - lo) / span``."""
    ref = sums[_REF]
    joined = _at(hist, n, x, new, lo, span) - ref
    for lag in range(window + 1):
        partner = new - lag
        if partner < start:
            break
        sums[_LAGS + lag] += joined * (_at(hist, n, x, partner, lo, span) - ref)
    sums[_SUM] += joined


@jit(inline=True)
def _drop(
    hist: NDArray[np.float64], n: int, x: NDArray[np.float64], lo: float, span: float,
    start: int, end: int, window: int, sums: NDArray[np.float64],
) -> None:  # fmt: skip
    """:func:`drop_sums` on the stream ``(hist[:n], x)`` scaled as ``(v - lo) / span``."""
    ref = sums[_REF]
    left = _at(hist, n, x, start, lo, span) - ref
    for lag in range(window + 1):
        partner = start + lag
        if partner >= end:
            break
        sums[_LAGS + lag] -= left * (_at(hist, n, x, partner, lo, span) - ref)
    sums[_SUM] -= left


@jit
def push_sums(
    stream: NDArray[np.float64], start: int, new: int, window: int, sums: NDArray[np.float64]
) -> None:
    """Update ``sums`` as ``stream[new]`` joins the history ``stream[start:new]`` (scaled)."""
    _push(stream, stream.shape[0], stream[:0], 0.0, 1.0, start, new, window, sums)


@jit
def drop_sums(
    stream: NDArray[np.float64], start: int, end: int, window: int, sums: NDArray[np.float64]
) -> None:
    """Update ``sums`` as ``stream[start]`` leaves the history ``stream[start:end]``."""
    _drop(stream, stream.shape[0], stream[:0], 0.0, 1.0, start, end, window, sums)


@jit(inline=True)
def fit_work(n: int, window: int) -> int:
    """Entries of work space :func:`fit_from_sums` needs for ``n`` inputs and ``L``."""
    return n + 2 * window * window + 3 * window + 1


@jit
def fit_from_sums(
    scaled: NDArray[np.float64],
    window: int,
    ridge: float,
    sums: NDArray[np.float64],
    coef: NDArray[np.float64],
    work: NDArray[np.float64],
) -> float:
    """:func:`fit_linear` on the history ``scaled`` ``(n,)`` from its running sums.

    Each pair column's sums are the history's, less the ``O(L)`` products at its two ends:
    ``O(L^3)`` work instead of ``O(n L)``. The same system and solver as :func:`fit_linear`;
    the Gram matrix differs from it by rounding only. ``work``: at least
    :func:`fit_work` entries of work space (nothing is allocated).
    """
    n = scaled.shape[0]
    n_pairs = n - window
    ref = sums[_REF]
    c = work[:n]  # only its ends are read: the first and the last L inputs
    for t in range(min(window, n)):
        c[t] = scaled[t] - ref
    for t in range(max(n_pairs, window), n):
        c[t] = scaled[t] - ref
    shift = work[n : n + window + 1]  # column i's sum of c: the history's less both ends
    for i in range(window + 1):
        acc = sums[_SUM]
        for t in range(i):
            acc -= c[t]
        for t in range(i + n_pairs, n):
            acc -= c[t]
        shift[i] = acc / n_pairs
    start = n + window + 1
    gram = work[start : start + window * (window + 1)].reshape((window, window + 1))
    for i in range(window):
        for j in range(i, window + 1):
            lag = j - i
            acc = sums[_LAGS + lag]
            for t in range(i):  # products of the history before column i's first pair
                acc -= c[t] * c[t + lag]
            for t in range(i + n_pairs, n - lag):  # and after its last
                acc -= c[t] * c[t + lag]
            gram[i, j] = acc - n_pairs * shift[i] * shift[j]
    return _solve(gram, ridge, ref, shift, coef, work[start + window * (window + 1) :])


@jit
def refresh_history(
    hist: NDArray[np.float64],
    n: int,
    lo: float,
    span: float,
    window: int,
    sums: NDArray[np.float64],
) -> None:
    """:func:`refresh_sums` of the raw history ``hist[:n]`` scaled as ``(x - lo) / span``."""
    scaled = np.empty(n)
    for t in range(n):
        scaled[t] = (hist[t] - lo) / span
    refresh_sums(scaled, window, sums)


@jit
def extend_history(
    hist: NDArray[np.float64],
    n: int,
    history: int,
    lo: float,
    span: float,
    window: int,
    x: NDArray[np.float64],
    sums: NDArray[np.float64],
) -> None:
    """Update ``sums`` as the raw block ``x`` joins the raw history ``hist[:n]``.

    Input by input (:func:`push_sums`), the oldest leaving (:func:`drop_sums`) once the
    history holds ``history`` inputs.
    """
    start = 0
    for new in range(n, n + x.shape[0]):
        if new - start == history:
            _drop(hist, n, x, lo, span, start, new, window, sums)
            start += 1
        _push(hist, n, x, lo, span, start, new, window, sums)
