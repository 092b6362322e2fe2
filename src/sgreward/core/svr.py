"""A compiled epsilon-SVR solver: libsvm's SMO, transcribed for the paper's tiny problems.

The paper's predictor (Eqs. 5-6) is refitted at every action on about a hundred
(window, next input) pairs. libsvm solves such a problem in microseconds, but calling it
through scikit-learn costs far more than the solve, and it cannot be called from compiled
code. :func:`solve_epsilon_svr` is a transcription of libsvm 3.x's ``Solver::Solve`` for
epsilon-SVR as scikit-learn vendors it (``sklearn/svm/src/libsvm/svm.cpp``, version 1.9):
the same dual with ``2 n`` variables, the same second-order working-set selection, the
same shrinking heuristic, the same single-precision kernel cache entries (``Qfloat``) and
the same ``rho``. It reproduces ``SVR(kernel="rbf")`` to rounding; the remaining
differences come from the order of the five multiply-adds of a dot product (BLAS against a
plain loop) and are below 1e-12 in the tests (``tests/test_predictors.py``).

Only what the package needs is transcribed: RBF kernel, unit sample weights,
``max_iter = -1``, ``shrinking = True``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from sgreward._jit import jit

__all__ = ["MAX_SVR_ITERATIONS", "solve_epsilon_svr"]

_TAU = 1e-12  # libsvm's TAU
#: Iteration cap of every fit (scikit-learn's ``max_iter``): a fit that reaches it stops
#: with its current iterate, as libsvm does, so that no configuration can make a fit hang.
#: Problems of the paper's size need a few hundred to a few thousand iterations.
MAX_SVR_ITERATIONS = 100_000
_LOWER, _UPPER, _FREE = 0, 1, 2


class _Kernel(NamedTuple):
    """``SVR_Q``: the signed ``2n x 2n`` matrix of an epsilon-SVR, rows computed on demand.

    ``rows[k]`` holds ``K(x_k, x_j)`` as float32 once ``done[k]`` (libsvm's kernel cache);
    variable ``t`` of the dual is sample ``sample[t]`` with sign ``sign[t]``; ``qd`` is the
    diagonal. ``sign``, ``sample`` and ``qd`` are permuted by shrinking.
    """

    x: NDArray[np.float64]
    x_square: NDArray[np.float64]
    gamma: float
    rows: NDArray[np.float32]
    done: NDArray[np.bool_]
    sign: NDArray[np.int8]
    sample: NDArray[np.int64]
    qd: NDArray[np.float64]


class _Dual(NamedTuple):
    """``Solver``'s per-variable state, all shape ``(2n,)``, permuted by shrinking."""

    y: NDArray[np.int8]
    g: NDArray[np.float64]
    g_bar: NDArray[np.float64]
    status: NDArray[np.int8]
    alpha: NDArray[np.float64]
    p: NDArray[np.float64]
    c: NDArray[np.float64]
    active_set: NDArray[np.int64]


@jit
def _dot(x: NDArray[np.float64], i: int, j: int) -> float:
    s = 0.0
    for col in range(x.shape[1]):
        s += x[i, col] * x[j, col]
    return s


@jit
def _kernel_row(k: _Kernel, real_i: int) -> None:
    """Fill ``k.rows[real_i]`` with ``K(x_i, x_j)`` as float32, once (libsvm's cache)."""
    if k.done[real_i]:
        return
    x = k.x
    if real_i > 0 and k.done[real_i - 1]:  # a sample equal to the one before: same row
        same = True
        for col in range(x.shape[1]):
            if x[real_i, col] != x[real_i - 1, col]:
                same = False
                break
        if same:
            k.rows[real_i] = k.rows[real_i - 1]
            k.done[real_i] = True
            return
    for j in range(x.shape[0]):
        arg = k.x_square[real_i] + k.x_square[j] - 2.0 * _dot(x, real_i, j)
        k.rows[real_i, j] = np.float32(math.exp(-k.gamma * arg))
    k.done[real_i] = True


@jit
def _get_q(k: _Kernel, i: int, length: int, out: NDArray[np.float32]) -> None:
    """``SVR_Q::get_Q``: the first ``length`` entries of row ``i``, into ``out``."""
    real_i = k.sample[i]
    _kernel_row(k, real_i)
    si = np.float32(k.sign[i])
    for j in range(length):
        out[j] = si * np.float32(k.sign[j]) * k.rows[real_i, k.sample[j]]


@jit
def _status(alpha: float, c: float) -> int:
    if alpha >= c:
        return _UPPER
    if alpha <= 0.0:
        return _LOWER
    return _FREE


@jit
def _be_shrunk(d: _Dual, i: int, gmax1: float, gmax2: float) -> bool:
    """``Solver::be_shrunk``."""
    if d.status[i] == _UPPER:
        return bool(-d.g[i] > gmax1 if d.y[i] == 1 else -d.g[i] > gmax2)
    if d.status[i] == _LOWER:
        return bool(d.g[i] > gmax2 if d.y[i] == 1 else d.g[i] > gmax1)
    return False


@jit
def _swap(k: _Kernel, d: _Dual, i: int, j: int) -> None:
    """``Solver::swap_index`` (with ``SVR_Q::swap_index``)."""
    for arr in (k.sign, d.y, d.status):
        arr[i], arr[j] = arr[j], arr[i]
    for iarr in (k.sample, d.active_set):
        iarr[i], iarr[j] = iarr[j], iarr[i]
    for farr in (k.qd, d.g, d.alpha, d.p, d.g_bar, d.c):
        farr[i], farr[j] = farr[j], farr[i]


@jit
def _reconstruct(k: _Kernel, d: _Dual, active_size: int, buf: NDArray[np.float32]) -> int:
    """``Solver::reconstruct_gradient``; returns the new active size (all variables)."""
    l2 = int(d.g.shape[0])
    if active_size == l2:
        return l2
    g = d.g
    for j in range(active_size, l2):
        g[j] = d.g_bar[j] + d.p[j]
    nr_free = 0
    for j in range(active_size):
        if d.status[j] == _FREE:
            nr_free += 1
    if nr_free * l2 > 2 * active_size * (l2 - active_size):
        for i in range(active_size, l2):
            _get_q(k, i, active_size, buf)
            for j in range(active_size):
                if d.status[j] == _FREE:
                    g[i] += d.alpha[j] * np.float64(buf[j])
    else:
        for i in range(active_size):
            if d.status[i] == _FREE:
                _get_q(k, i, l2, buf)
                alpha_i = d.alpha[i]
                for j in range(active_size, l2):
                    g[j] += alpha_i * np.float64(buf[j])
    return l2


@jit
def _select(
    k: _Kernel, d: _Dual, active_size: int, buf: NDArray[np.float32], tol: float
) -> tuple[int, int]:
    """``Solver::select_working_set`` (WSS 3); ``j == -1`` when already optimal."""
    y, g, status, qd = d.y, d.g, d.status, k.qd
    gmax = -math.inf
    gmax2 = -math.inf
    gmax_idx = -1
    gmin_idx = -1
    obj_diff_min = math.inf
    for t in range(active_size):
        if y[t] == 1:
            if status[t] != _UPPER and -g[t] >= gmax:
                gmax = -g[t]
                gmax_idx = t
        elif status[t] != _LOWER and g[t] >= gmax:
            gmax = g[t]
            gmax_idx = t
    i = gmax_idx
    # libsvm finds Gmax2 and the second index in one pass; Gmax2 needs no kernel row, so
    # it is found first and the row of i is computed only if the stopping test fails
    # (same result, and a solve that is already optimal computes no kernel at all).
    for j in range(active_size):
        if y[j] == 1:
            if status[j] != _LOWER and g[j] >= gmax2:
                gmax2 = g[j]
        elif status[j] != _UPPER and -g[j] >= gmax2:
            gmax2 = -g[j]
    if gmax + gmax2 < tol or i == -1:
        return gmax_idx, -1
    _get_q(k, i, active_size, buf)
    for j in range(active_size):
        if y[j] == 1:
            if status[j] != _LOWER:
                grad_diff = gmax + g[j]
                if grad_diff > 0:
                    quad = qd[i] + qd[j] - 2.0 * y[i] * np.float64(buf[j])
                    obj_diff = -(grad_diff * grad_diff) / (quad if quad > 0 else _TAU)
                    if obj_diff <= obj_diff_min:
                        gmin_idx = j
                        obj_diff_min = obj_diff
        elif status[j] != _UPPER:
            grad_diff = gmax - g[j]
            if grad_diff > 0:
                quad = qd[i] + qd[j] + 2.0 * y[i] * np.float64(buf[j])
                obj_diff = -(grad_diff * grad_diff) / (quad if quad > 0 else _TAU)
                if obj_diff <= obj_diff_min:
                    gmin_idx = j
                    obj_diff_min = obj_diff
    return gmax_idx, gmin_idx


@jit
def _shrink(
    k: _Kernel, d: _Dual, active_size: int, unshrink: bool, tol: float, buf: NDArray[np.float32]
) -> tuple[int, bool]:
    """``Solver::do_shrinking``; returns the new active size and ``unshrink`` flag."""
    y, g, status = d.y, d.g, d.status
    gmax1 = -math.inf  # max { -y_i grad_i | i in I_up }
    gmax2 = -math.inf  # max { y_i grad_i | i in I_low }
    for t in range(active_size):
        if y[t] == 1:
            if status[t] != _UPPER and -g[t] >= gmax1:
                gmax1 = -g[t]
            if status[t] != _LOWER and g[t] >= gmax2:
                gmax2 = g[t]
        else:
            if status[t] != _UPPER and -g[t] >= gmax2:
                gmax2 = -g[t]
            if status[t] != _LOWER and g[t] >= gmax1:
                gmax1 = g[t]
    if not unshrink and gmax1 + gmax2 <= tol * 10:
        unshrink = True
        active_size = _reconstruct(k, d, active_size, buf)
    t = 0
    while t < active_size:
        if _be_shrunk(d, t, gmax1, gmax2):
            active_size -= 1
            while active_size > t:
                if not _be_shrunk(d, active_size, gmax1, gmax2):
                    _swap(k, d, t, active_size)
                    break
                active_size -= 1
        t += 1
    return active_size, unshrink


@jit
def _rho(d: _Dual, active_size: int) -> float:
    """``Solver::calculate_rho``."""
    nr_free = 0
    ub = math.inf
    lb = -math.inf
    sum_free = 0.0
    for i in range(active_size):
        yg = d.y[i] * d.g[i]
        if d.status[i] == _UPPER:
            if d.y[i] == -1:
                ub = min(ub, yg)
            else:
                lb = max(lb, yg)
        elif d.status[i] == _LOWER:
            if d.y[i] == 1:
                ub = min(ub, yg)
            else:
                lb = max(lb, yg)
        else:
            nr_free += 1
            sum_free += yg
    return float(sum_free / nr_free if nr_free > 0 else (ub + lb) / 2.0)


@jit
def _update_pair(k: _Kernel, d: _Dual, i: int, j: int, q_i: NDArray[np.float32]) -> None:
    """The two-variable step of ``Solver::Solve`` (bounds handled as libsvm does)."""
    alpha = d.alpha
    c_i = d.c[i]
    c_j = d.c[j]
    if d.y[i] != d.y[j]:
        quad = k.qd[i] + k.qd[j] + 2.0 * np.float64(q_i[j])
        if quad <= 0.0:
            quad = _TAU
        delta = (-d.g[i] - d.g[j]) / quad
        diff = alpha[i] - alpha[j]
        alpha[i] += delta
        alpha[j] += delta
        if diff > 0:
            if alpha[j] < 0:
                alpha[j] = 0.0
                alpha[i] = diff
        elif alpha[i] < 0:
            alpha[i] = 0.0
            alpha[j] = -diff
        if diff > c_i - c_j:
            if alpha[i] > c_i:
                alpha[i] = c_i
                alpha[j] = c_i - diff
        elif alpha[j] > c_j:
            alpha[j] = c_j
            alpha[i] = c_j + diff
    else:
        quad = k.qd[i] + k.qd[j] - 2.0 * np.float64(q_i[j])
        if quad <= 0.0:
            quad = _TAU
        delta = (d.g[i] - d.g[j]) / quad
        total = alpha[i] + alpha[j]
        alpha[i] -= delta
        alpha[j] += delta
        if total > c_i:
            if alpha[i] > c_i:
                alpha[i] = c_i
                alpha[j] = total - c_i
        elif alpha[j] < 0:
            alpha[j] = 0.0
            alpha[i] = total
        if total > c_j:
            if alpha[j] > c_j:
                alpha[j] = c_j
                alpha[i] = total - c_j
        elif alpha[i] < 0:
            alpha[i] = 0.0
            alpha[j] = total


@jit
def _update_g_bar(k: _Kernel, d: _Dual, i: int, was_upper: bool, buf: NDArray[np.float32]) -> None:
    """``G_bar`` after variable ``i`` entered or left its upper bound."""
    l2 = d.g.shape[0]
    _get_q(k, i, l2, buf)
    c_i = d.c[i]
    for t in range(l2):
        d.g_bar[t] += -c_i * np.float64(buf[t]) if was_upper else c_i * np.float64(buf[t])


@jit
def solve_epsilon_svr(
    x: NDArray[np.float64],
    target: NDArray[np.float64],
    c: float,
    epsilon: float,
    gamma: float,
    tol: float = 1e-3,
    max_iter: int = MAX_SVR_ITERATIONS,
) -> tuple[NDArray[np.float64], float, int]:
    """Solve the epsilon-SVR dual with an RBF kernel as libsvm does (shrinking on).

    Args:
        x: Features, shape ``(n, L)``.
        target: Targets, shape ``(n,)``.
        c: ``C``.
        epsilon: Tube width ``p``.
        gamma: RBF coefficient.
        tol: Stopping tolerance (libsvm's ``eps``; scikit-learn's ``tol``).
        max_iter: Iteration cap (scikit-learn's ``max_iter``; -1: none).

    Returns:
        ``(alpha (n,), rho, iterations)``: the dual coefficients ``alpha_i - alpha_i*`` and
        libsvm's ``rho`` (the intercept is ``-rho``).
    """
    n = x.shape[0]
    l2 = 2 * n
    x_square = np.empty(n)
    for i in range(n):
        x_square[i] = _dot(x, i, i)
    k = _Kernel(
        x,
        x_square,
        gamma,
        np.empty((n, n), dtype=np.float32),
        np.zeros(n, dtype=np.bool_),
        np.empty(l2, dtype=np.int8),
        np.empty(l2, dtype=np.int64),
        np.empty(l2),
    )
    d = _Dual(
        np.empty(l2, dtype=np.int8),
        np.empty(l2),
        np.zeros(l2),
        np.full(l2, _LOWER, dtype=np.int8),  # alpha = 0 < C: every variable at its lower bound
        np.zeros(l2),
        np.empty(l2),
        np.full(l2, c),
        np.arange(l2),
    )
    for t in range(n):
        k.sign[t], k.sign[t + n] = 1, -1
        k.sample[t], k.sample[t + n] = t, t
        # K(x_t, x_t) = exp(-gamma (|x_t|^2 + |x_t|^2 - 2 x_t.x_t)), with the dot that
        # gave |x_t|^2, as libsvm computes it: exp(-0.0) = 1 unless |x_t|^2 overflowed
        arg = x_square[t] + x_square[t] - 2.0 * x_square[t]
        k.qd[t] = 1.0 if arg == 0.0 else math.exp(-gamma * arg)
        k.qd[t + n] = k.qd[t]
        d.p[t], d.p[t + n] = epsilon - target[t], epsilon + target[t]
        d.y[t], d.y[t + n] = 1, -1
    d.g[:] = d.p  # alpha = 0: the gradient is the linear term
    q_i = np.empty(l2, dtype=np.float32)
    q_j = np.empty(l2, dtype=np.float32)
    active_size = l2
    unshrink = False
    iterations = 0
    counter = min(l2, 1000) + 1
    while True:
        if max_iter >= 0 and iterations >= max_iter:  # scikit-learn's cap, checked first
            break
        counter -= 1
        if counter == 0:
            counter = min(l2, 1000)
            active_size, unshrink = _shrink(k, d, active_size, unshrink, tol, q_i)
        i, j = _select(k, d, active_size, q_i, tol)
        if j == -1:
            active_size = _reconstruct(k, d, active_size, q_i)
            i, j = _select(k, d, active_size, q_i, tol)
            if j == -1:
                break
            counter = 1
        iterations += 1
        _get_q(k, i, active_size, q_i)
        _get_q(k, j, active_size, q_j)
        old_i = d.alpha[i]
        old_j = d.alpha[j]
        _update_pair(k, d, i, j, q_i)
        d_i = d.alpha[i] - old_i
        d_j = d.alpha[j] - old_j
        for t in range(active_size):
            d.g[t] += np.float64(q_i[t]) * d_i + np.float64(q_j[t]) * d_j
        u_i = d.status[i] == _UPPER
        u_j = d.status[j] == _UPPER
        d.status[i] = _status(d.alpha[i], d.c[i])
        d.status[j] = _status(d.alpha[j], d.c[j])
        if u_i != (d.status[i] == _UPPER):
            _update_g_bar(k, d, i, u_i, q_i)
        if u_j != (d.status[j] == _UPPER):
            _update_g_bar(k, d, j, u_j, q_j)
    rho = _rho(d, active_size)
    alpha_full = np.empty(l2)
    for t in range(l2):
        alpha_full[d.active_set[t]] = d.alpha[t]
    coef = np.empty(n)
    for t in range(n):
        coef[t] = alpha_full[t] - alpha_full[t + n]
    return coef, rho, iterations
