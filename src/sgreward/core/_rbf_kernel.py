"""The RBF kernel of Eq. 6 as libsvm computes it, for the solver (:mod:`sgreward.core._svr_solver`).

:func:`exp_neg` is the exponential of every compiled RBF kernel (the fit's matrix and the
predictions): vectorizable, within one ulp of libm's ``exp``. :func:`q_matrix` is the
epsilon-SVR dual's ``Q`` with libsvm's float32 entries, bit for bit. :func:`rbf_expansion`
is Eq. 6's kernel expansion, the SVR's prediction.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, cast

import numpy as np
from numba import types
from numba.core.extending import intrinsic
from numpy.typing import NDArray

from sgreward._jit import jit

__all__ = ["bits_float", "exp_float32", "exp_neg", "float_bits", "q_matrix", "rbf_expansion"]

_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # ln 2 split for Cody-Waite range reduction
_LN2_LO = 1.90821492927058770002e-10
#: Inputs below this are clamped (2^k stays a normal number); exp there is below 1e-307.
_EXP_FLOOR = -708.0
#: ``k + _EXP_SHIFT`` holds ``k + 1023`` in its low mantissa bits (integer-valued ``k``
#: with ``-1022 < k <= 0``): shifted left by 52, those are the bits of ``2^k``.
_EXP_SHIFT = 4503599627370496.0 + 1023.0  # 2^52 + 1023
#: Windows per block of :func:`rbf_expansion` (its inner loops run over a block).
_WINDOWS = 32
#: Entries of the kernel matrix per call of :func:`exp_float32`: this many full rows' worth
#: (bounds the buffers).
_BLOCK = 16


def _bitcast(src: Any, dst: Any) -> Any:
    """A numba intrinsic reinterpreting a 64-bit value's bits (an LLVM bitcast, vectorizable)."""

    def typer(typingctx: Any, x: Any) -> Any:
        def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
            return builder.bitcast(args[0], context.get_value_type(dst))

        return dst(src), codegen

    return intrinsic(typer)


#: The bits of a float64 as an int64, and back.
float_bits = cast(Callable[[float], np.int64], _bitcast(types.float64, types.int64))
bits_float = cast(Callable[[np.int64], float], _bitcast(types.int64, types.float64))


@jit(inline=True)
def exp_neg(v: float) -> float:
    """``exp(v)`` for ``v <= 0``, within one ulp of libm's, branch-free (vectorizable).

    ``v`` is clamped to ``[_EXP_FLOOR, 0]``: below, the result is ``exp(-708)`` (about
    3e-308) instead of a smaller number or 0; above 0 it is 1. An RBF kernel's argument
    ``-gamma |a - b|^2`` is never positive, but libsvm's form ``|a|^2 + |b|^2 - 2 a.b``
    can round to a positive value (readings of large magnitude and small spread), where
    ``exp`` would exceed the kernel's bound of 1, or overflow.
    """
    v = min(max(v, _EXP_FLOOR), 0.0)
    # np.floor, not math.floor: numba's math.floor returns an int64, and converting
    # float64 to int64 has no vector instruction without AVX-512 (the loop ran scalar)
    k = np.floor(v * _LOG2E + 0.5)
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
    return float(p * bits_float(float_bits(k + _EXP_SHIFT) << 52))  # p 2^k


@jit(contract=True)
def exp_float32(args: NDArray[np.float64], out: NDArray[np.float32]) -> None:
    """``out = float32(exp(args))`` for ``args <= 0``, by :func:`exp_neg`.

    Compiled with multiply-adds fused (FMA) in :func:`exp_neg`'s Horner steps, which halves
    their cost and stays within one ulp of libm's ``exp`` (tested), so that the float32
    entries are libsvm's.
    """
    for t in range(args.shape[0]):
        out[t] = np.float32(exp_neg(args[t]))


@jit
def q_matrix(
    x: NDArray[np.float64], x_square: NDArray[np.float64], gamma: float, columns: int
) -> NDArray[np.float32]:
    """The dual's ``Q = [[K, -K], [-K, K]]`` in float32, shape ``(2 n, max(2 n, columns))``.

    Columns from ``2 n`` on (``columns`` pads the rows for the solver's loops) are 0.

    ``K(x_a, x_b) = exp(-gamma (|x_a|^2 + |x_b|^2 - 2 x_a . x_b))`` with libsvm's operations
    in libsvm's order (the dot product summed over features in order, from 0), so each
    entry is libsvm's ``Qfloat``. ``K(a, b)`` and ``K(b, a)`` are the same operations (bit
    for bit symmetric, as in libsvm), so only ``b >= a`` is computed and the rest copied.
    Every loop runs over a whole row or a row's part (they vectorize).
    """
    n, width = x.shape
    xt = np.ascontiguousarray(x.T)
    q = np.empty((2 * n, max(2 * n, columns)), dtype=np.float32)
    q[:, 2 * n :] = 0.0
    size = min(n, _BLOCK) * n  # the upper triangle's rows in batches of this many entries
    args = np.empty(size)
    values = np.empty(size, dtype=np.float32)
    dot = np.empty(n)
    first = 0
    while first < n:
        used, last = 0, first  # rows [first, last) of the triangle, in args[:used]
        while last < n and used + (n - last) <= size:
            a, m = last, n - last  # row a's entries b = a .. n - 1
            # features two at a time, each added in order: ((0 + p0) + p1) + p2 ...
            for b in range(m):
                dot[b] = 0.0
            col = 0
            while col + 2 <= width:
                x0, x1 = xt[col, a:], xt[col + 1, a:]
                a0, a1 = x0[0], x1[0]
                for b in range(m):
                    dot[b] = (dot[b] + a0 * x0[b]) + a1 * x1[b]
                col += 2
            row, sa, sb = args[used : used + m], x_square[a], x_square[a:]
            if col < width:
                x0 = xt[col, a:]
                a0 = x0[0]
                for b in range(m):
                    row[b] = -gamma * (sa + sb[b] - 2.0 * (dot[b] + a0 * x0[b]))
            else:
                for b in range(m):
                    row[b] = -gamma * (sa + sb[b] - 2.0 * dot[b])
            used += m
            last += 1
        exp_float32(args[:used], values[:used])
        used = 0
        for a in range(first, last):
            m = n - a
            k, top = values[used : used + m], q[a, a:n]
            for b in range(m):
                top[b] = k[b]
            used += m
        first = last
    for a in range(1, n):  # the lower triangle of K
        top = q[a]
        for b in range(a):
            top[b] = q[b, a]
    for a in range(n):
        top, bottom = q[a], q[a + n]
        for b in range(n):  # four loops: one with three stores did not vectorize
            top[b + n] = -top[b]
        for b in range(n):
            bottom[b] = -top[b]
        for b in range(n):
            bottom[b + n] = top[b]
    return q


@jit
def rbf_expansion(
    scaled: NDArray[np.float64],
    starts: NDArray[np.int64],
    window: int,
    svt: NDArray[np.float64],
    coef: NDArray[np.float64],
    gamma: float,
    out: NDArray[np.float64],
) -> None:
    """Eq. 6's sum ``sum_q coef_q exp(-gamma |w - sv_q|^2)`` for windows of a stream.

    Window ``k`` is ``scaled[starts[k] : starts[k] + L]``; ``out[k]`` gets its sum (without
    the intercept). Each window's operations are those of one window alone, in the same
    order (``|w - sv_q|^2`` summed over the window from its first input, the terms added
    in support vector order from 0), so a window's sum does not depend on the others.
    Windows go in blocks of :data:`_WINDOWS`: one exponential loop over a block's kernel
    values, and four windows' in-order sums side by side (each sum is a chain of
    dependent additions; four chains overlap).

    Args:
        scaled: Inputs in the predictor's units, shape ``(n,)``.
        starts: First input of each window, shape ``(m,)``, each ``<= n - L``.
        window: ``L``.
        svt: Support vectors by column, shape ``(L, n_sv)``.
        coef: Dual coefficients, shape ``(>= n_sv,)``.
        gamma: RBF coefficient.
        out: Sums, shape ``(>= m,)``.
    """
    n_terms = svt.shape[1]
    block = min(_WINDOWS, starts.shape[0])  # one window (the estimators' rows): one row
    arg = np.empty(block * n_terms)  # window w's kernel values at arg[w n_sv :]
    for first in range(0, starts.shape[0], block):
        size = min(block, starts.shape[0] - first)
        for w in range(size):
            row, start = arg[w * n_terms : (w + 1) * n_terms], starts[first + w]
            for q in range(n_terms):
                row[q] = 0.0
            for col in range(window):
                value, sv = scaled[start + col], svt[col]
                for q in range(n_terms):
                    t = value - sv[q]
                    row[q] += t * t
        for u in range(size * n_terms):
            arg[u] = exp_neg(-gamma * arg[u])
        quads = size - size % 4
        for w in range(0, quads, 4):
            r0, r1, r2, r3 = w * n_terms, (w + 1) * n_terms, (w + 2) * n_terms, (w + 3) * n_terms
            a0 = a1 = a2 = a3 = 0.0
            for q in range(n_terms):
                c = coef[q]
                a0 += c * arg[r0 + q]
                a1 += c * arg[r1 + q]
                a2 += c * arg[r2 + q]
                a3 += c * arg[r3 + q]
            out[first + w], out[first + w + 1] = a0, a1  # no slice store: it compiles a check
            out[first + w + 2], out[first + w + 3] = a2, a3
        for w in range(quads, size):
            r0, a0 = w * n_terms, 0.0
            for q in range(n_terms):
                a0 += coef[q] * arg[r0 + q]
            out[first + w] = a0
