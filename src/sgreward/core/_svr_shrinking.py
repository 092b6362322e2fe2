"""libsvm's shrinking, for the epsilon-SVR solver (:mod:`sgreward.core._svr_solver`).

``Solver::do_shrinking`` and what it needs: which variables leave the active set (``be_shrunk``),
the swaps that move them to its end (``swap_index``: Q's rows at once, its columns after
each shrinking, in one pass over the rows), the gradient of the shrunk variables rebuilt
when they come back (``reconstruct_gradient``), and the masks of I_up and I_low the
solver's loops read (0 or ``-inf``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sgreward._jit import jit

__all__ = ["FREE", "LOWER", "UPPER", "masks", "reconstruct", "shrink", "unmask"]

#: libsvm's ``alpha_status``: at the lower bound (0), at the upper (C), or free.
LOWER, UPPER, FREE = 0, 1, 2


@jit
def masks(y: int, status: int) -> tuple[float, float]:
    """0 or -inf: whether a variable is in I_up (may increase) and in I_low (may decrease)."""
    up = status != UPPER if y == 1 else status != LOWER
    low = status != LOWER if y == 1 else status != UPPER
    return (0.0 if up else -math.inf), (0.0 if low else -math.inf)


@jit
def unmask(
    y: NDArray[np.int8],
    status: NDArray[np.int8],
    upm: NDArray[np.float64],
    lowm: NDArray[np.float64],
    first: int,
    last: int,
) -> None:
    """The masks of :func:`masks` for positions ``[first, last)`` (unshrunk variables)."""
    for t in range(first, last):
        upm[t], lowm[t] = masks(y[t], status[t])


@jit
def _shrink_candidate(status: int, y: int, g: float, gmax1: float, gmax2: float) -> bool:
    """``Solver::be_shrunk`` for one variable."""
    if status == UPPER:
        return -g > gmax1 if y == 1 else -g > gmax2
    if status == LOWER:
        return g > gmax2 if y == 1 else g > gmax1
    return False


@jit
def reconstruct(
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
        if status[j] == FREE:
            nr_free += 1
    if nr_free * l2 > 2 * active_size * (l2 - active_size):
        for i in range(active_size, l2):
            q_i = q[i]
            for j in range(active_size):
                if status[j] == FREE:
                    g[i] += alpha[j] * np.float64(q_i[j])
    else:
        for i in range(active_size):
            if status[i] == FREE:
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


@jit(inline=True)
def _swap_index(
    q: NDArray[np.float32], t: int, u: int, y: NDArray[np.int8], status: NDArray[np.int8],
    active_set: NDArray[np.int64], qd: NDArray[np.float64], g: NDArray[np.float64],
    alpha: NDArray[np.float64], p: NDArray[np.float64], g_bar: NDArray[np.float64],
    yf: NDArray[np.float64], upm: NDArray[np.float64], lowm: NDArray[np.float64],
) -> None:  # fmt: skip
    """``Solver::swap_index`` of positions ``t`` and ``u`` (Q's columns: :func:`_swap_columns`)."""
    row_t, row_u = q[t], q[u]
    for k in range(y.shape[0]):
        row_t[k], row_u[k] = row_u[k], row_t[k]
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


@jit(inline=True)
def _shrinking_maxima(
    y: NDArray[np.int8], status: NDArray[np.int8], g: NDArray[np.float64], active_size: int
) -> tuple[float, float]:
    """``Solver::do_shrinking``'s ``max {-y G | I_up}`` and ``max {y G | I_low}`` (the last)."""
    gmax1 = gmax2 = -math.inf
    for t in range(active_size):
        if y[t] == 1:
            if status[t] != UPPER and -g[t] >= gmax1:
                gmax1 = -g[t]
            if status[t] != LOWER and g[t] >= gmax2:
                gmax2 = g[t]
        else:
            if status[t] != UPPER and -g[t] >= gmax2:
                gmax2 = -g[t]
            if status[t] != LOWER and g[t] >= gmax1:
                gmax1 = g[t]
    return gmax1, gmax2


@jit
def shrink(
    q: NDArray[np.float32], y: NDArray[np.int8], status: NDArray[np.int8],
    active_set: NDArray[np.int64], qd: NDArray[np.float64], g: NDArray[np.float64],
    alpha: NDArray[np.float64], p: NDArray[np.float64], g_bar: NDArray[np.float64],
    yf: NDArray[np.float64], upm: NDArray[np.float64], lowm: NDArray[np.float64],
    swap_first: NDArray[np.int64], swap_second: NDArray[np.int64], active_size: int,
    unshrink: bool, tol: float,
) -> tuple[int, bool]:  # fmt: skip
    """``Solver::do_shrinking``: returns the new ``(active_size, unshrink)``."""
    l2 = y.shape[0]
    gmax1, gmax2 = _shrinking_maxima(y, status, g, active_size)
    if not unshrink and gmax1 + gmax2 <= tol * 10:
        unshrink = True
        reconstruct(q, status, alpha, g, g_bar, p, active_size)
        unmask(y, status, upm, lowm, active_size, l2)
        active_size = l2
    before = active_size
    swaps = 0
    t = 0
    while t < active_size:
        if _shrink_candidate(status[t], y[t], g[t], gmax1, gmax2):
            active_size -= 1
            while active_size > t:
                u = active_size
                if not _shrink_candidate(status[u], y[u], g[u], gmax1, gmax2):
                    _swap_index(q, t, u, y, status, active_set, qd, g, alpha, p, g_bar, yf,
                                upm, lowm)  # fmt: skip
                    swap_first[swaps], swap_second[swaps] = t, u
                    swaps += 1
                    break
                active_size -= 1
        t += 1
    _swap_columns(q, swap_first, swap_second, swaps)
    for t in range(active_size, before):  # shrunk: out of the loops' maxima
        upm[t] = lowm[t] = -math.inf
    return active_size, unshrink
