"""A compiled epsilon-SVR solver: libsvm's SMO, transcribed for the paper's tiny problems.

The paper's predictor (Eqs. 5-6) is refitted at every action on about a hundred
(window, next input) pairs. :func:`solve_epsilon_svr` is a transcription of libsvm 3.x's
``Solver::Solve`` for epsilon-SVR as scikit-learn vendors it
(``sklearn/svm/src/libsvm/svm.cpp``, version 1.9): the same dual with ``2 n`` variables,
the same second-order working-set selection (WSS 3), the same shrinking heuristic, the same
single-precision kernel entries (``Qfloat``), the same ``rho`` and the same ``max_iter``.
It follows libsvm's iterates step by step, so it returns ``SVR(kernel="rbf")``'s solution,
not merely another solution within the tolerance (``tests/engines/test_engines.py`` and
``tests/core/test_svr.py`` compare them on 900 problems).

What differs is only how the work is done, for problems this small:

* the whole ``2 n x 2 n`` matrix ``Q = [[K, -K], [-K, K]]`` (float32, libsvm's entries) is
  computed once, when the solver first needs a row (libsvm computes rows on demand into a
  cache), and kept in the solver's current order of variables: shrinking's
  ``swap_index`` swaps its rows (at once) and columns (row by row, after each shrinking),
  so every row the iterations read is contiguous (no gather through the permutation, the
  first cost of the previous transcription). It is four times libsvm's kernel matrix
  (64 MB at the largest history), which at that size costs as much as it saves;
* the kernel's exponential (:mod:`sgreward.core._rbf_kernel`) is vectorizable and within one ulp
  of libm's, compiled with fused multiply-adds for the matrix, so its float32 entries are
  libsvm's (tested on 10^5 arguments);
* the working-set selection's maxima and minimum are taken over integer keys that order
  as the floats do (:func:`_order_key`): numba vectorizes an integer maximum, not a float
  one. The gradient update computes the next selection's maxima in the same loop;
* everything per iteration is written out in one function over plain arrays: a compiled
  call with array arguments costs a reference-count update per array.

The exact transcription is the reason it is not faster still: each of libsvm's iterations
reads the whole active set twice (the second index's objective, with a division per
variable, and the gradient update), a few hundred iterations per fit.

Only what the package needs is transcribed: RBF kernel, unit sample weights, shrinking.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sgreward._jit import jit
from sgreward.core._rbf_kernel import bits_float, float_bits, q_matrix

__all__ = ["MAX_SVR_ITERATIONS", "solve_epsilon_svr"]

_TAU = 1e-12  # libsvm's TAU
#: Iteration cap of every fit (scikit-learn's ``max_iter``): a fit that reaches it stops
#: with its current iterate, as libsvm does, so that no configuration can make a fit hang.
#: Problems of the paper's size need a few hundred to a few thousand iterations.
MAX_SVR_ITERATIONS = 100_000
#: The per-variable loops run over the active set rounded up to a multiple of this (the
#: variables past it are masked out): whole vectors of 4 doubles, two at a time, as LLVM
#: compiles them for AVX2, so that no loop ends in a scalar remainder.
_LANES = 8
_LOWER, _UPPER, _FREE = 0, 1, 2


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


@jit(inline=True)
def _order_key(v: float) -> np.int64:
    """An int64 that orders as ``v`` does (NaN-free; -0.0 sorts below 0.0).

    numba vectorizes an integer maximum but not a floating-point one, so the solver's
    maxima and minima are taken over these keys. The solver's arrays never hold -0.0
    beside 0.0 (``x + 0.0`` is never -0.0; the objective is never 0.0), so the order is
    the floats' order there. The map is its own inverse (:func:`_from_key`).
    """
    bits = float_bits(v)
    return bits ^ ((bits >> 63) & np.int64(0x7FFFFFFFFFFFFFFF))


@jit(inline=True)
def _from_key(key: np.int64) -> float:
    """The float whose :func:`_order_key` is ``key``."""
    return float(bits_float(key ^ ((key >> 63) & np.int64(0x7FFFFFFFFFFFFFFF))))


_KEY_MIN = np.int64(-0x7FFFFFFFFFFFFFFF - 1)
_KEY_MAX = np.int64(0x7FFFFFFFFFFFFFFF)


@jit(inline=True)
def _selection_keys(
    y: float, g: float, upm: float, lowm: float
) -> tuple[float, np.int64, np.int64]:
    """One variable's part in WSS 3's maxima.

    Returns ``-y G`` (``-inf`` outside I_up) and the :func:`_order_key` of it and of
    ``y G`` (``-inf`` outside I_low).
    """
    v = -y * g + upm
    return v, _order_key(v), _order_key(y * g + lowm)


@jit
def _gradient_maxima(
    yf: NDArray[np.float64],
    g: NDArray[np.float64],
    upm: NDArray[np.float64],
    lowm: NDArray[np.float64],
    up_grad: NDArray[np.float64],
    n: int,
) -> tuple[float, float]:
    """WSS 3's ``max {-y_t G_t | t in I_up}`` and ``max {y_t G_t | t in I_low}`` over ``[0, n)``.

    Also writes ``up_grad[t] = -y_t G_t`` (``-inf`` outside I_up), for :func:`_last_equal`.
    The gradient update computes the same after each step (in ``solve_epsilon_svr``).
    """
    up = low = _KEY_MIN
    for t in range(n):
        up_grad[t], key_up, key_low = _selection_keys(yf[t], g[t], upm[t], lowm[t])
        up, low = max(up, key_up), max(low, key_low)
    return _from_key(up), _from_key(low)


@jit
def _last_equal(values: NDArray[np.float64], n: int, value: float) -> int:
    """The last ``t < n`` with ``values[t] == value``, or -1 (a vectorizable maximum)."""
    last = -1
    for t in range(n):
        last = max(last, t if values[t] == value else -1)
    return last


@jit
def _masks(y: int, status: int) -> tuple[float, float]:
    """0 or -inf: whether a variable is in I_up (may increase) and in I_low (may decrease)."""
    up = status != _UPPER if y == 1 else status != _LOWER
    low = status != _LOWER if y == 1 else status != _UPPER
    return (0.0 if up else -math.inf), (0.0 if low else -math.inf)


@jit
def _padded(size: int) -> int:
    """``size`` rounded up to a multiple of :data:`_LANES`."""
    return -(-size // _LANES) * _LANES


@jit
def _unmask(
    y: NDArray[np.int8],
    status: NDArray[np.int8],
    upm: NDArray[np.float64],
    lowm: NDArray[np.float64],
    first: int,
    last: int,
) -> None:
    """The masks of :func:`_masks` for positions ``[first, last)`` (unshrunk variables)."""
    for t in range(first, last):
        upm[t], lowm[t] = _masks(y[t], status[t])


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
    q: NDArray[np.float32],
    status: NDArray[np.int8],
    alpha: NDArray[np.float64],
    g: NDArray[np.float64],
    g_bar: NDArray[np.float64],
    p: NDArray[np.float64],
    active_size: int,
) -> None:
    """``Solver::reconstruct_gradient``: the gradient of the shrunk variables."""
    l2 = p.shape[0]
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
            q_i = q[i]
            for j in range(active_size):
                if status[j] == _FREE:
                    g[i] += alpha[j] * np.float64(q_i[j])
    else:
        for i in range(active_size):
            if status[i] == _FREE:
                q_i, alpha_i = q[i], alpha[i]
                for j in range(active_size, l2):
                    g[j] += alpha_i * np.float64(q_i[j])


@jit
def _swap_columns(
    q: NDArray[np.float32], first: NDArray[np.int64], second: NDArray[np.int64], m: int
) -> None:
    """The column half of ``m`` swaps of ``Solver::swap_index``, row by row.

    Shrinking swaps rows at once (they are contiguous) and columns here, afterwards, in one
    pass over the rows: a column swap alone walks the matrix with a stride of a row, which
    for large problems costs a cache and TLB miss per row and swap.
    """
    for r in range(q.shape[0]):
        row = q[r]
        for k in range(m):
            t, u = first[k], second[k]
            row[t], row[u] = row[u], row[t]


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
    l2p = _padded(l2)  # the per-variable arrays' length
    x_square = np.empty(n)
    for t in range(n):
        s = 0.0
        for col in range(x.shape[1]):
            s += x[t, col] * x[t, col]
        x_square[t] = s
    # Variable t is alpha_t (y = +1) for t < n and alpha*_{t-n} (y = -1) after; shrinking
    # permutes the variables, and active_set[t] is the variable now at position t.
    qd = np.ones(l2p)
    y = np.empty(l2, dtype=np.int8)
    p = np.empty(l2)
    g = np.zeros(l2p)
    g_bar = np.zeros(l2)
    status = np.full(l2, _LOWER, dtype=np.int8)  # alpha = 0 < C: all at the lower bound
    alpha = np.zeros(l2)
    active_set = np.arange(l2)
    for t in range(n):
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
    q = np.zeros((1, 1), dtype=np.float32)
    if not start_optimal:
        q = q_matrix(x, x_square, gamma, l2p)
    # y as a float, and the membership of I_up and I_low as 0 / -inf (-inf for the shrunk
    # variables and the padding too: the loops run past the active set to a whole vector)
    yf = np.ones(l2p)
    upm = np.full(l2p, -math.inf)
    lowm = np.full(l2p, -math.inf)
    for t in range(l2):
        yf[t] = y[t]
    _unmask(y, status, upm, lowm, 0, l2)
    obj = np.empty(l2p)
    up_grad = np.empty(l2p)
    swap_first = np.empty(l2, dtype=np.int64)  # one shrinking's swaps
    swap_second = np.empty(l2, dtype=np.int64)
    fresh = False  # whether gmax, gmax2 and up_grad are those of the current gradient
    gmax = gmax2 = -math.inf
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
            fresh = False
            swaps = 0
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
                _reconstruct(q, status, alpha, g, g_bar, p, active_size)
                _unmask(y, status, upm, lowm, active_size, l2)
                active_size = l2
            before = active_size
            t = 0
            while t < active_size:
                if _shrink_candidate(status[t], y[t], g[t], gmax1, gmax2):
                    active_size -= 1
                    while active_size > t:
                        u = active_size
                        if not _shrink_candidate(status[u], y[u], g[u], gmax1, gmax2):
                            # Solver::swap_index: Q's rows now, its columns below
                            row_t, row_u = q[t], q[u]
                            for k in range(l2):
                                row_t[k], row_u[k] = row_u[k], row_t[k]
                            swap_first[swaps], swap_second[swaps] = t, u
                            swaps += 1
                            y[t], y[u] = y[u], y[t]
                            status[t], status[u] = status[u], status[t]
                            active_set[t], active_set[u] = active_set[u], active_set[t]
                            qd[t], qd[u] = qd[u], qd[t]
                            g[t], g[u] = g[u], g[t]
                            alpha[t], alpha[u] = alpha[u], alpha[t]
                            p[t], p[u] = p[u], p[t]
                            g_bar[t], g_bar[u] = g_bar[u], g_bar[t]
                            yf[t], yf[u] = yf[u], yf[t]
                            upm[t], upm[u] = upm[u], upm[t]
                            lowm[t], lowm[u] = lowm[u], lowm[t]
                            break
                        active_size -= 1
                t += 1
            _swap_columns(q, swap_first, swap_second, swaps)
            for t in range(active_size, before):  # shrunk: out of the loops' maxima
                upm[t] = lowm[t] = -math.inf
        # Solver::select_working_set (WSS 3), once or, after reconstructing, twice
        i = j = -1
        for attempt in range(2):
            # gmax over I_up of -y g (libsvm keeps the last maximum), gmax2 over I_low of y g;
            # after a step the gradient update has computed them
            span = _padded(active_size)  # <= l2p
            if not fresh:
                gmax, gmax2 = _gradient_maxima(yf, g, upm, lowm, up_grad, span)
            fresh = False
            i = _last_equal(up_grad, span, gmax) if gmax > -math.inf else -1
            j = -1
            if gmax + gmax2 >= tol and i != -1:
                two_yi, qdi, q_i = 2.0 * yf[i], qd[i], q[i]
                least = _KEY_MAX
                for t in range(span):  # the second index: the largest decrease
                    grad_diff = gmax + yf[t] * g[t]
                    quad = (qdi + qd[t]) - (two_yi * yf[t]) * np.float64(q_i[t])
                    quad = quad if quad > 0 else _TAU
                    value = -(grad_diff * grad_diff) / quad
                    # `&`, not `and`: a short circuit makes the loop load lowm under a mask
                    value = value if (grad_diff > 0) & (lowm[t] == 0.0) else math.inf
                    obj[t] = value
                    least = min(least, _order_key(value))
                lowest = _from_key(least)  # libsvm keeps the last minimum
                j = _last_equal(obj, span, lowest) if lowest < math.inf else -1
            if j != -1 or attempt == 1:
                break
            # optimal on the active set: reconstruct the whole gradient and check again
            if active_size < l2:
                _reconstruct(q, status, alpha, g, g_bar, p, active_size)
                _unmask(y, status, upm, lowm, active_size, l2)
            active_size = l2
            counter = 1  # shrink at the next iteration
        if j == -1:
            break
        iterations += 1
        # the two-variable step, bounds handled as libsvm does (unit weights: C_i = C_j)
        old_i, old_j = alpha[i], alpha[j]
        if y[i] != y[j]:
            quad = qd[i] + qd[j] + 2.0 * np.float64(q[i, j])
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
            quad = qd[i] + qd[j] - 2.0 * np.float64(q[i, j])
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
        # alpha_status and G_bar (libsvm updates them after G; neither depends on G)
        for v, old_status in ((i, status[i]), (j, status[j])):
            status[v] = _UPPER if alpha[v] >= c else (_LOWER if alpha[v] <= 0.0 else _FREE)
            upm[v], lowm[v] = _masks(y[v], status[v])
            was_upper = old_status == _UPPER
            if was_upper != (status[v] == _UPPER):
                step = -c if was_upper else c
                for t in range(l2):
                    g_bar[t] += step * np.float64(q[v, t])
        # the gradient, and the next selection's maxima with it
        up = low = _KEY_MIN
        for t in range(span):  # past the active set: masked, and G is rebuilt on unshrinking
            gt = g[t] + (np.float64(q[i, t]) * d_i + np.float64(q[j, t]) * d_j)
            g[t] = gt
            up_grad[t], key_up, key_low = _selection_keys(yf[t], gt, upm[t], lowm[t])
            up, low = max(up, key_up), max(low, key_low)
        gmax, gmax2 = _from_key(up), _from_key(low)
        fresh = True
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
