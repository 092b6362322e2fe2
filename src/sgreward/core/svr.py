"""A compiled epsilon-SVR solver: libsvm's SMO, transcribed for the paper's tiny problems.

The paper's predictor (Eqs. 5-6) is refitted at every action on about a hundred
(window, next input) pairs. :func:`solve_epsilon_svr` is a transcription of libsvm 3.x's
``Solver::Solve`` for epsilon-SVR as scikit-learn vendors it
(``sklearn/svm/src/libsvm/svm.cpp``, version 1.9): the same dual with ``2 n`` variables,
the same second-order working-set selection (WSS 3), the same shrinking heuristic, the same
single-precision kernel entries (``Qfloat``), the same ``rho`` and the same ``max_iter``.
It follows libsvm's iterates step by step, so it returns ``SVR(kernel="rbf")``'s solution,
not merely another solution within the tolerance (``tests/test_engines.py`` compares them
on 480 problems).

What differs is only how the work is done, for problems this small:

* the kernel matrix is computed in full, once, when the solver first needs a row
  (libsvm computes rows on demand into a cache), with its symmetry ``K(a, b) = K(b, a)``
  (bit for bit, as libsvm computes both) and a vectorizable exponential accurate to one
  ulp (:func:`exp_neg`), so the single-precision entries equal libsvm's;
* the per-iteration steps (selection, the two-variable update, the gradient updates) are
  written out in one loop over plain arrays: a compiled call with array arguments costs a
  reference-count update per array, which dominated the time of the first transcription.

Only what the package needs is transcribed: RBF kernel, unit sample weights, shrinking.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sgreward._jit import jit

__all__ = ["MAX_SVR_ITERATIONS", "exp_neg", "solve_epsilon_svr"]

_TAU = 1e-12  # libsvm's TAU
#: Iteration cap of every fit (scikit-learn's ``max_iter``): a fit that reaches it stops
#: with its current iterate, as libsvm does, so that no configuration can make a fit hang.
#: Problems of the paper's size need a few hundred to a few thousand iterations.
MAX_SVR_ITERATIONS = 100_000
_LOWER, _UPPER, _FREE = 0, 1, 2

_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # ln 2 split for Cody-Waite range reduction
_LN2_LO = 1.90821492927058770002e-10
#: Inputs below this are clamped (2^k stays a normal number); exp there is below 1e-307.
_EXP_FLOOR = -708.0
_POW2 = np.array([2.0**k for k in range(-1022, 1)])


@jit(inline=True)
def exp_neg(v: float) -> float:
    """``exp(v)`` for ``v <= 0``, within one ulp of libm's, branch-free (vectorizable).

    ``v`` below :data:`_EXP_FLOOR` is clamped (the result is then ``exp(-708)``, about
    3e-308, instead of a smaller number or 0).
    """
    v = max(v, _EXP_FLOOR)
    k = math.floor(v * _LOG2E + 0.5)
    r = (v - k * _LN2_HI) - k * _LN2_LO  # |r| <= ln(2) / 2
    p = 1.0 / 6227020800.0  # Taylor series of exp(r) to r^13 (error < 1e-16)
    p = p * r + 1.0 / 479001600.0
    p = p * r + 1.0 / 39916800.0
    p = p * r + 1.0 / 3628800.0
    p = p * r + 1.0 / 362880.0
    p = p * r + 1.0 / 40320.0
    p = p * r + 1.0 / 5040.0
    p = p * r + 1.0 / 720.0
    p = p * r + 1.0 / 120.0
    p = p * r + 1.0 / 24.0
    p = p * r + 1.0 / 6.0
    p = p * r + 0.5
    p = p * r + 1.0
    p = p * r + 1.0
    return float(p * _POW2[int(k) + 1022])


@jit
def _kernel_matrix(
    x: NDArray[np.float64], x_square: NDArray[np.float64], gamma: float
) -> NDArray[np.float32]:
    """``K(x_a, x_b) = exp(-gamma (|x_a|^2 + |x_b|^2 - 2 x_a . x_b))`` as float32, ``(n, n)``.

    Each entry is computed with libsvm's operations in libsvm's order (the dot product
    summed over features in order), so ``K`` is libsvm's, and symmetric bit for bit; the
    loops over ``b`` are written to vectorize.
    """
    n, width = x.shape
    xt = np.ascontiguousarray(x.T)
    k = np.empty((n, n), dtype=np.float32)
    dot = np.empty(n)
    for a in range(n):
        dot[a:] = 0.0
        for col in range(width):
            xa = x[a, col]
            for b in range(a, n):
                dot[b] += xa * xt[col, b]
        for b in range(a, n):
            k[a, b] = np.float32(exp_neg(-gamma * (x_square[a] + x_square[b] - 2.0 * dot[b])))
    for a in range(n):
        for b in range(a):
            k[a, b] = k[b, a]
    return k


@jit
def _optimal_at_start(y: NDArray[np.int8], g: NDArray[np.float64], tol: float) -> bool:
    """The stopping test of the first working-set selection (all ``alpha = 0``)."""
    gmax = -math.inf
    gmax2 = -math.inf
    found = False
    for t in range(y.shape[0]):  # at alpha = 0 every variable is at its lower bound
        if y[t] == 1:
            if -g[t] >= gmax:
                gmax = -g[t]
                found = True
        elif -g[t] >= gmax2:
            gmax2 = -g[t]
    return not found or gmax + gmax2 < tol


@jit
def _select_i(
    yf: NDArray[np.float64],
    g: NDArray[np.float64],
    upm: NDArray[np.float64],
    lowm: NDArray[np.float64],
    n: int,
) -> tuple[float, int, float]:
    """WSS 3's first index: the last maximum of -y g over I_up, and max of y g over I_low.

    Four interleaved lanes break the loop's dependency chain; the lanes' results are
    combined so that the index is the last one holding the maximum, as in libsvm.
    """
    b0 = b1 = b2 = b3 = -math.inf
    i0 = i1 = i2 = i3 = -1
    m0 = m1 = m2 = m3 = -math.inf
    t = 0
    while t + 4 <= n:
        v0 = -yf[t] * g[t] + upm[t]
        v1 = -yf[t + 1] * g[t + 1] + upm[t + 1]
        v2 = -yf[t + 2] * g[t + 2] + upm[t + 2]
        v3 = -yf[t + 3] * g[t + 3] + upm[t + 3]
        if v0 >= b0:
            b0, i0 = v0, t
        if v1 >= b1:
            b1, i1 = v1, t + 1
        if v2 >= b2:
            b2, i2 = v2, t + 2
        if v3 >= b3:
            b3, i3 = v3, t + 3
        m0 = max(m0, yf[t] * g[t] + lowm[t])
        m1 = max(m1, yf[t + 1] * g[t + 1] + lowm[t + 1])
        m2 = max(m2, yf[t + 2] * g[t + 2] + lowm[t + 2])
        m3 = max(m3, yf[t + 3] * g[t + 3] + lowm[t + 3])
        t += 4
    while t < n:
        v0 = -yf[t] * g[t] + upm[t]
        if v0 >= b0:
            b0, i0 = v0, t
        m0 = max(m0, yf[t] * g[t] + lowm[t])
        t += 1
    best, idx = b0, i0
    for b, k in ((b1, i1), (b2, i2), (b3, i3)):
        if b > best or (b == best and k > idx):
            best, idx = b, k
    if best == -math.inf:
        idx = -1
    return best, idx, max(max(m0, m1), max(m2, m3))


@jit
def _last_min(values: NDArray[np.float64], n: int) -> int:
    """The last index of the minimum of ``values[:n]`` if it is finite, else -1."""
    b0 = b1 = b2 = b3 = math.inf
    i0 = i1 = i2 = i3 = -1
    t = 0
    while t + 4 <= n:
        if values[t] <= b0:
            b0, i0 = values[t], t
        if values[t + 1] <= b1:
            b1, i1 = values[t + 1], t + 1
        if values[t + 2] <= b2:
            b2, i2 = values[t + 2], t + 2
        if values[t + 3] <= b3:
            b3, i3 = values[t + 3], t + 3
        t += 4
    while t < n:
        if values[t] <= b0:
            b0, i0 = values[t], t
        t += 1
    best, idx = b0, i0
    for b, k in ((b1, i1), (b2, i2), (b3, i3)):
        if b < best or (b == best and k > idx):
            best, idx = b, k
    return idx if best < math.inf else -1


@jit
def _masks(y: int, status: int) -> tuple[float, float]:
    """0 or -inf: whether a variable is in I_up (may increase) and in I_low (may decrease)."""
    up = status != _UPPER if y == 1 else status != _LOWER
    low = status != _LOWER if y == 1 else status != _UPPER
    return (0.0 if up else -math.inf), (0.0 if low else -math.inf)


@jit
def _shrink_candidate(status: int, y: int, g: float, gmax1: float, gmax2: float) -> bool:
    """``Solver::be_shrunk`` for one variable."""
    if status == _UPPER:
        return -g > gmax1 if y == 1 else -g > gmax2
    if status == _LOWER:
        return g > gmax2 if y == 1 else g > gmax1
    return False


@jit
def _reconstruct(
    kmat: NDArray[np.float32],
    sign: NDArray[np.int8],
    sample: NDArray[np.int64],
    status: NDArray[np.int8],
    alpha: NDArray[np.float64],
    g: NDArray[np.float64],
    g_bar: NDArray[np.float64],
    p: NDArray[np.float64],
    active_size: int,
) -> None:
    """``Solver::reconstruct_gradient``: the gradient of the shrunk variables."""
    l2 = g.shape[0]
    if active_size == l2:
        return
    for j in range(active_size, l2):
        g[j] = g_bar[j] + p[j]
    nr_free = 0
    for j in range(active_size):
        if status[j] == _FREE:
            nr_free += 1
    if nr_free * l2 > 2 * active_size * (l2 - active_size):
        for i in range(active_size, l2):
            row, si = sample[i], np.float32(sign[i])
            for j in range(active_size):
                if status[j] == _FREE:
                    q = si * np.float32(sign[j]) * kmat[row, sample[j]]
                    g[i] += alpha[j] * np.float64(q)
    else:
        for i in range(active_size):
            if status[i] == _FREE:
                row, si, alpha_i = sample[i], np.float32(sign[i]), alpha[i]
                for j in range(active_size, l2):
                    q = si * np.float32(sign[j]) * kmat[row, sample[j]]
                    g[j] += alpha_i * np.float64(q)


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
    for t in range(n):
        s = 0.0
        for col in range(x.shape[1]):
            s += x[t, col] * x[t, col]
        x_square[t] = s
    # Variable t of the dual is sample[t] with sign[t]; shrinking permutes all of these.
    sign = np.empty(l2, dtype=np.int8)
    sample = np.empty(l2, dtype=np.int64)
    qd = np.empty(l2)
    y = np.empty(l2, dtype=np.int8)
    p = np.empty(l2)
    g = np.empty(l2)
    g_bar = np.zeros(l2)
    status = np.full(l2, _LOWER, dtype=np.int8)  # alpha = 0 < C: all at the lower bound
    alpha = np.zeros(l2)
    active_set = np.arange(l2)
    for t in range(n):
        sign[t], sign[t + n] = 1, -1
        sample[t], sample[t + n] = t, t
        # K(x_t, x_t) as libsvm computes it: exp(-0.0) = 1 unless |x_t|^2 overflowed
        arg = x_square[t] + x_square[t] - 2.0 * x_square[t]
        qd[t] = 1.0 if arg == 0.0 else math.exp(-gamma * arg)
        qd[t + n] = qd[t]
        p[t], p[t + n] = epsilon - target[t], epsilon + target[t]
        y[t], y[t + n] = 1, -1
    for t in range(l2):
        g[t] = p[t]  # alpha = 0: the gradient is the linear term
    # An already optimal problem needs no kernel (e.g. every target inside the tube).
    start_optimal = _optimal_at_start(y, g, tol)
    kmat = np.zeros((1, 1), dtype=np.float32)
    if not start_optimal:
        kmat = _kernel_matrix(x, x_square, gamma)
    yf = np.empty(l2)  # y as a float, and the membership of I_up and I_low as 0 / -inf
    upm = np.empty(l2)
    lowm = np.empty(l2)
    for t in range(l2):
        yf[t] = y[t]
        upm[t], lowm[t] = _masks(y[t], status[t])
    obj_buf = np.empty(l2)
    signf = np.empty(l2, dtype=np.float32)
    for t in range(l2):
        signf[t] = sign[t]
    q_i = np.empty(l2, dtype=np.float32)
    q_j = np.empty(l2, dtype=np.float32)
    active_size = l2
    unshrink = False
    iterations = 0
    counter = min(l2, 1000) + 1
    while not start_optimal:
        if max_iter >= 0 and iterations >= max_iter:  # scikit-learn's cap, checked first
            break
        counter -= 1
        if counter == 0:  # Solver::do_shrinking
            counter = min(l2, 1000)
            gmax1 = -math.inf  # max { -y_t grad_t | t in I_up }
            gmax2 = -math.inf  # max { y_t grad_t | t in I_low }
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
                _reconstruct(kmat, sign, sample, status, alpha, g, g_bar, p, active_size)
                active_size = l2
            t = 0
            while t < active_size:
                if _shrink_candidate(status[t], y[t], g[t], gmax1, gmax2):
                    active_size -= 1
                    while active_size > t:
                        u = active_size
                        if not _shrink_candidate(status[u], y[u], g[u], gmax1, gmax2):
                            # Solver::swap_index (with SVR_Q::swap_index)
                            sign[t], sign[u] = sign[u], sign[t]
                            y[t], y[u] = y[u], y[t]
                            status[t], status[u] = status[u], status[t]
                            sample[t], sample[u] = sample[u], sample[t]
                            active_set[t], active_set[u] = active_set[u], active_set[t]
                            qd[t], qd[u] = qd[u], qd[t]
                            g[t], g[u] = g[u], g[t]
                            alpha[t], alpha[u] = alpha[u], alpha[t]
                            p[t], p[u] = p[u], p[t]
                            g_bar[t], g_bar[u] = g_bar[u], g_bar[t]
                            yf[t], yf[u] = yf[u], yf[t]
                            signf[t], signf[u] = signf[u], signf[t]
                            upm[t], upm[u] = upm[u], upm[t]
                            lowm[t], lowm[u] = lowm[u], lowm[t]
                            break
                        active_size -= 1
                t += 1
        # Solver::select_working_set (WSS 3), once or, after reconstructing, twice
        i = j = -1
        for attempt in range(2):
            # gmax over I_up of -y g (libsvm keeps the last maximum), gmax2 over I_low of y g
            gmax, i, gmax2 = _select_i(yf, g, upm, lowm, active_size)
            j = -1
            if gmax + gmax2 >= tol and i != -1:
                row, si, yi = sample[i], np.float32(sign[i]), yf[i]
                two_yi = 2.0 * yi
                qdi = qd[i]
                for t in range(active_size):
                    q = si * signf[t] * kmat[row, sample[t]]
                    q_i[t] = q
                    grad_diff = gmax + yf[t] * g[t]
                    quad = (qdi + qd[t]) - (two_yi * yf[t]) * np.float64(q)
                    quad = quad if quad > 0 else _TAU
                    obj = -(grad_diff * grad_diff) / quad
                    obj_buf[t] = obj if (grad_diff > 0 and lowm[t] == 0.0) else math.inf
                j = _last_min(obj_buf, active_size)
            if j != -1 or attempt == 1:
                break
            # optimal on the active set: reconstruct the whole gradient and check again
            if active_size < l2:
                _reconstruct(kmat, sign, sample, status, alpha, g, g_bar, p, active_size)
            active_size = l2
            counter = 1  # shrink at the next iteration
        if j == -1:
            break
        iterations += 1
        # the two-variable step, bounds handled as libsvm does (unit weights: C_i = C_j)
        row_j, sj = sample[j], np.float32(sign[j])
        for t in range(active_size):
            q_j[t] = sj * signf[t] * kmat[row_j, sample[t]]
        old_i, old_j = alpha[i], alpha[j]
        if y[i] != y[j]:
            quad = qd[i] + qd[j] + 2.0 * np.float64(q_i[j])
            delta = (-g[i] - g[j]) / (quad if quad > 0.0 else _TAU)
            diff = alpha[i] - alpha[j]
            alpha[i] += delta
            alpha[j] += delta
            if diff > 0:
                if alpha[j] < 0:
                    alpha[j], alpha[i] = 0.0, diff
            elif alpha[i] < 0:
                alpha[i], alpha[j] = 0.0, -diff
            if diff > c - c:
                if alpha[i] > c:
                    alpha[i], alpha[j] = c, c - diff
            elif alpha[j] > c:
                alpha[j], alpha[i] = c, c + diff
        else:
            quad = qd[i] + qd[j] - 2.0 * np.float64(q_i[j])
            delta = (g[i] - g[j]) / (quad if quad > 0.0 else _TAU)
            total = alpha[i] + alpha[j]
            alpha[i] -= delta
            alpha[j] += delta
            if total > c:
                if alpha[i] > c:
                    alpha[i], alpha[j] = c, total - c
            elif alpha[j] < 0:
                alpha[j], alpha[i] = 0.0, total
            if total > c:
                if alpha[j] > c:
                    alpha[j], alpha[i] = c, total - c
            elif alpha[i] < 0:
                alpha[i], alpha[j] = 0.0, total
        d_i, d_j = alpha[i] - old_i, alpha[j] - old_j
        for t in range(active_size):
            g[t] += np.float64(q_i[t]) * d_i + np.float64(q_j[t]) * d_j
        # alpha_status and G_bar
        for v, old_status in ((i, status[i]), (j, status[j])):
            status[v] = _UPPER if alpha[v] >= c else (_LOWER if alpha[v] <= 0.0 else _FREE)
            upm[v], lowm[v] = _masks(y[v], status[v])
            was_upper = old_status == _UPPER
            if was_upper != (status[v] == _UPPER):
                row, sv = sample[v], np.float32(sign[v])
                for t in range(l2):
                    q = np.float64(sv * np.float32(sign[t]) * kmat[row, sample[t]])
                    g_bar[t] += -c * q if was_upper else c * q
    # Solver::calculate_rho
    nr_free = 0
    ub = math.inf
    lb = -math.inf
    sum_free = 0.0
    for t in range(active_size):
        yg = y[t] * g[t]
        if status[t] == _UPPER:
            if y[t] == -1:
                ub = min(ub, yg)
            else:
                lb = max(lb, yg)
        elif status[t] == _LOWER:
            if y[t] == 1:
                ub = min(ub, yg)
            else:
                lb = max(lb, yg)
        else:
            nr_free += 1
            sum_free += yg
    rho = sum_free / nr_free if nr_free > 0 else (ub + lb) / 2.0
    alpha_full = np.empty(l2)
    for t in range(l2):
        alpha_full[active_set[t]] = alpha[t]
    coef = np.empty(n)
    for t in range(n):
        coef[t] = alpha_full[t] - alpha_full[t + n]
    return coef, float(rho), iterations
