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
* the two loops of an iteration (the second index, the gradient update) are written out
  in :func:`solve_epsilon_svr`, and its helpers take numbers: a compiled call with array
  arguments, even an inlined one, counts a reference to each array (as helpers over
  arrays, the step and the status updates cost 8% of a fit, measured). Shrinking
  (:mod:`sgreward.core._svr_shrinking`) runs once per ``min(2 n, 1000)`` iterations.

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
from sgreward.core._svr_shrinking import FREE, LOWER, UPPER, masks, reconstruct, shrink, unmask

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
def _padded(size: int) -> int:
    """``size`` rounded up to a multiple of :data:`_LANES`."""
    return -(-size // _LANES) * _LANES


@jit
def _start(
    x: NDArray[np.float64],
    target: NDArray[np.float64],
    epsilon: float,
    gamma: float,
    qd: NDArray[np.float64],
    y: NDArray[np.int8],
    p: NDArray[np.float64],
    g: NDArray[np.float64],
) -> NDArray[np.float64]:
    """The problem at ``alpha = 0``: ``Q``'s diagonal, ``y``, the linear term and gradient.

    Variable ``t`` is ``alpha_t`` (``y = +1``) for ``t < n`` and ``alpha*_{t-n}``
    (``y = -1``) after. Returns ``|x_t|^2`` per pair, shape ``(n,)``.
    """
    n = x.shape[0]
    x_square = np.empty(n)
    for t in range(n):
        s = 0.0
        for col in range(x.shape[1]):
            s += x[t, col] * x[t, col]
        x_square[t] = s
    for t in range(n):
        # K(x_t, x_t) as libsvm computes it: exp(-0.0) = 1 unless |x_t|^2 overflowed
        arg = x_square[t] + x_square[t] - 2.0 * x_square[t]
        qd[t] = 1.0 if arg == 0.0 else math.exp(-gamma * arg)
        qd[t + n] = qd[t]
        p[t], p[t + n] = epsilon - target[t], epsilon + target[t]
        y[t], y[t + n] = 1, -1
    for t in range(2 * n):
        g[t] = p[t]  # alpha = 0: the gradient is the linear term
    return x_square


@jit(inline=True)
def _two_variable_step(
    same_sign: bool, qd_i: float, qd_j: float, q_ij: float, g_i: float, g_j: float,
    alpha_i: float, alpha_j: float, c: float,
) -> tuple[float, float]:  # fmt: skip
    """The new ``(alpha_i, alpha_j)`` of the two-variable step (``same_sign``: ``y_i == y_j``).

    Bounds handled as libsvm does, with unit weights (``C_i = C_j = c``).

    Numbers in, numbers out: an inlined helper over arrays counts a reference to each at
    every iteration (8% of the solver's time, measured).
    """
    if not same_sign:
        quad = qd_i + qd_j + 2.0 * q_ij
        delta = (-g_i - g_j) / (quad if quad > 0.0 else _TAU)
        diff = alpha_i - alpha_j
        alpha_i += delta
        alpha_j += delta
        if diff > 0:
            if alpha_j < 0:
                alpha_j, alpha_i = 0.0, diff
        elif alpha_i < 0:
            alpha_i, alpha_j = 0.0, -diff
        if diff > c - c:
            if alpha_i > c:
                alpha_i, alpha_j = c, c - diff
        elif alpha_j > c:
            alpha_j, alpha_i = c, c + diff
        return alpha_i, alpha_j
    quad = qd_i + qd_j - 2.0 * q_ij
    delta = (g_i - g_j) / (quad if quad > 0.0 else _TAU)
    total = alpha_i + alpha_j
    alpha_i -= delta
    alpha_j += delta
    if total > c:
        if alpha_i > c:
            alpha_i, alpha_j = c, total - c
    elif alpha_j < 0:
        alpha_j, alpha_i = 0.0, total
    if total > c:
        if alpha_j > c:
            alpha_j, alpha_i = c, total - c
    elif alpha_i < 0:
        alpha_i, alpha_j = 0.0, total
    return alpha_i, alpha_j


@jit(inline=True)
def _status(alpha: float, c: float) -> int:
    """Libsvm's ``alpha_status`` of a variable: at the upper bound, the lower, or free."""
    return UPPER if alpha >= c else (LOWER if alpha <= 0.0 else FREE)


@jit
def _add_row(g_bar: NDArray[np.float64], q: NDArray[np.float32], v: int, step: float) -> None:
    """``G_bar += step Q_v``: variable ``v`` reached or left the upper bound (rare)."""
    for t in range(g_bar.shape[0]):
        g_bar[t] += step * np.float64(q[v, t])


@jit
def _rho(
    y: NDArray[np.int8], g: NDArray[np.float64], status: NDArray[np.int8], active_size: int
) -> float:
    """``Solver::calculate_rho``: the free variables' mean ``y G``, else its bounds' middle."""
    nr_free = 0
    ub = math.inf
    lb = -math.inf
    sum_free = 0.0
    for t in range(active_size):
        yg = y[t] * g[t]
        if status[t] == UPPER:
            if y[t] == -1:
                ub = min(ub, yg)
            else:
                lb = max(lb, yg)
        elif status[t] == LOWER:
            if y[t] == 1:
                ub = min(ub, yg)
            else:
                lb = max(lb, yg)
        else:
            nr_free += 1
            sum_free += yg
    return sum_free / nr_free if nr_free > 0 else (ub + lb) / 2.0


@jit
def _dual_coef(alpha: NDArray[np.float64], active_set: NDArray[np.int64]) -> NDArray[np.float64]:
    """``alpha_t - alpha*_t`` per pair, the variables back in their first order."""
    l2 = alpha.shape[0]
    n = l2 // 2
    alpha_full = np.empty(l2)
    for t in range(l2):
        alpha_full[active_set[t]] = alpha[t]
    coef = np.empty(n)
    for t in range(n):
        coef[t] = alpha_full[t] - alpha_full[t + n]
    return coef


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
    l2 = 2 * x.shape[0]
    l2p = _padded(l2)  # the per-variable arrays' length
    # shrinking permutes the variables: active_set[t] is the variable now at position t
    qd, y, p, g = np.ones(l2p), np.empty(l2, dtype=np.int8), np.empty(l2), np.zeros(l2p)
    x_square = _start(x, target, epsilon, gamma, qd, y, p, g)
    g_bar = np.zeros(l2)
    status = np.full(l2, LOWER, dtype=np.int8)  # alpha = 0 < C: all at the lower bound
    alpha, active_set = np.zeros(l2), np.arange(l2)
    # An already optimal problem needs no kernel (e.g. every target inside the tube).
    start_optimal = _optimal_at_start(y, g, tol)
    q = np.zeros((1, 1), dtype=np.float32)
    if not start_optimal:
        q = q_matrix(x, x_square, gamma, l2p)
    # y as a float, and the membership of I_up and I_low as 0 / -inf (-inf for the shrunk
    # variables and the padding too: the loops run past the active set to a whole vector)
    yf, upm, lowm = np.ones(l2p), np.full(l2p, -math.inf), np.full(l2p, -math.inf)
    for t in range(l2):
        yf[t] = y[t]
    unmask(y, status, upm, lowm, 0, l2)
    obj, up_grad = np.empty(l2p), np.empty(l2p)
    swaps = np.empty((2, l2), dtype=np.int64)  # one shrinking's swaps: (first, second)
    fresh = False  # whether gmax, gmax2 and up_grad are those of the current gradient
    gmax = gmax2 = -math.inf
    active_size, unshrink, iterations = l2, False, 0
    counter = min(l2, 1000) + 1
    while not start_optimal:
        if max_iter >= 0 and iterations >= max_iter:  # scikit-learn's cap, checked first
            break
        counter -= 1
        if counter == 0:  # Solver::do_shrinking
            counter = min(l2, 1000)
            fresh = False
            active_size, unshrink = shrink(
                q, y, status, active_set, qd, g, alpha, p, g_bar, yf, upm, lowm, swaps[0],
                swaps[1], active_size, unshrink, tol,
            )  # fmt: skip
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
                reconstruct(q, status, alpha, g, g_bar, p, active_size)
                unmask(y, status, upm, lowm, active_size, l2)
            active_size = l2
            counter = 1  # shrink at the next iteration
        if j == -1:
            break
        iterations += 1
        old_i, old_j = alpha[i], alpha[j]
        alpha[i], alpha[j] = _two_variable_step(
            y[i] == y[j], qd[i], qd[j], np.float64(q[i, j]), g[i], g[j], old_i, old_j, c
        )
        for v in (i, j):  # alpha_status and G_bar (libsvm updates them after G)
            was_upper = status[v] == UPPER
            status[v] = _status(alpha[v], c)
            upm[v], lowm[v] = masks(y[v], status[v])
            if was_upper != (status[v] == UPPER):
                _add_row(g_bar, q, v, -c if was_upper else c)
        # the gradient, and the next selection's maxima with it
        d_i, d_j = alpha[i] - old_i, alpha[j] - old_j
        up = low = _KEY_MIN
        for t in range(span):  # past the active set: masked, and G is rebuilt on unshrinking
            gt = g[t] + (np.float64(q[i, t]) * d_i + np.float64(q[j, t]) * d_j)
            g[t] = gt
            up_grad[t], key_up, key_low = _selection_keys(yf[t], gt, upm[t], lowm[t])
            up, low = max(up, key_up), max(low, key_low)
        gmax, gmax2 = _from_key(up), _from_key(low)
        fresh = True
    return _dual_coef(alpha, active_set), _rho(y, g, status, active_size), iterations
