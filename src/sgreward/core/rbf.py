"""The RBF kernel of Eq. 6 as libsvm computes it, for the solver in :mod:`sgreward.core.svr`.

:func:`exp_neg` is the exponential of every compiled RBF kernel (the fit's matrix and the
predictions): vectorizable, within one ulp of libm's ``exp``. :func:`q_matrix` is the
epsilon-SVR dual's ``Q`` with libsvm's float32 entries, bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, cast

import numpy as np
from numba import types
from numba.core.extending import intrinsic
from numpy.typing import NDArray

from sgreward._jit import jit

__all__ = ["bits_float", "exp_float32", "exp_neg", "float_bits", "q_matrix"]

_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # ln 2 split for Cody-Waite range reduction
_LN2_LO = 1.90821492927058770002e-10
#: Inputs below this are clamped (2^k stays a normal number); exp there is below 1e-307.
_EXP_FLOOR = -708.0
#: Rows of the kernel matrix computed per call of :func:`exp_float32` (bounds the buffers).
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
    return float(p * bits_float((np.int64(k) + 1023) << 52))  # p 2^k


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
    x: NDArray[np.float64], x_square: NDArray[np.float64], gamma: float
) -> NDArray[np.float32]:
    """The dual's ``Q = [[K, -K], [-K, K]]`` in float32, shape ``(2 n, 2 n)``.

    ``K(x_a, x_b) = exp(-gamma (|x_a|^2 + |x_b|^2 - 2 x_a . x_b))`` with libsvm's operations
    in libsvm's order (the dot product summed over features in order, from 0), so each
    entry is libsvm's ``Qfloat``, and ``K(a, b)`` and ``K(b, a)`` are the same operations
    (bit for bit symmetric, as in libsvm). Every loop runs over a whole row (they vectorize).
    """
    n, width = x.shape
    xt = np.ascontiguousarray(x.T)
    q = np.empty((2 * n, 2 * n), dtype=np.float32)
    block = min(n, _BLOCK)  # rows at a time: one call of the exponential per block
    args = np.empty((block, n))
    values = np.empty((block, n), dtype=np.float32)
    dot = np.empty(n)
    for first in range(0, n, block):
        rows = min(block, n - first)
        for r in range(rows):
            a = first + r
            # features two at a time, each added in order: ((0 + p0) + p1) + p2 ...
            for b in range(n):
                dot[b] = 0.0
            col = 0
            while col + 2 <= width:
                x0, x1 = xt[col], xt[col + 1]
                a0, a1 = x0[a], x1[a]
                for b in range(n):
                    dot[b] = (dot[b] + a0 * x0[b]) + a1 * x1[b]
                col += 2
            row, sa = args[r], x_square[a]
            if col < width:
                x0 = xt[col]
                a0 = x0[a]
                for b in range(n):
                    row[b] = -gamma * (sa + x_square[b] - 2.0 * (dot[b] + a0 * x0[b]))
            else:
                for b in range(n):
                    row[b] = -gamma * (sa + x_square[b] - 2.0 * dot[b])
        exp_float32(args[:rows].reshape(-1), values[:rows].reshape(-1))
        for r in range(rows):
            k, top, bottom = values[r], q[first + r], q[first + r + n]
            for b in range(n):  # four loops: one with four stores does not vectorize
                top[b] = k[b]
            for b in range(n):
                top[b + n] = -k[b]
            for b in range(n):
                bottom[b] = -k[b]
            for b in range(n):
                bottom[b + n] = k[b]
    return q
