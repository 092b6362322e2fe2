"""A generator's state in three flat buffers, so that a compiled call receives it cheaply.

numba unboxes each array of a :class:`~sgreward.core.state.GeneratorState` on every call
from Python (about 0.2 us apiece, 4 us for its 22 arrays); :func:`pack` lays the arrays
out in three buffers (float64, int64, bool) and returns the state as *views* of them, so
that Python code and the kernels keep reading and writing the same memory, while a
compiled entry point takes the buffers and rebuilds the views inside (:func:`unpack`).
``scratch`` (work space that grows) stays an array of its own.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple, TypeVar, cast

import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.numpy_support import carray
from numpy.typing import NDArray

from sgreward._jit import jit
from sgreward._types import BoolArray, FloatArray, IntArray
from sgreward.core.state import GeneratorState

__all__ = ["PackedState", "pack", "stack", "unpack", "views"]

_BUFFERS = (np.float64, np.int64, np.bool_)
T = TypeVar("T", bound=np.generic)


class PackedState(NamedTuple):
    """The buffers of a packed state, and where each field lies in them.

    Attributes:
        floats: The float64 fields, one after another.
        ints: The int64 fields.
        flags: The bool fields.
        layout: ``(n_fields, 4)``: each field's offset in its buffer and its shape (up to
            three dimensions, 1 where it has fewer), in ``GeneratorState`` order.
    """

    floats: NDArray[Any]
    ints: NDArray[Any]
    flags: NDArray[Any]
    layout: IntArray


def _kinds(state: GeneratorState) -> list[int]:
    """The buffer (index of :data:`_BUFFERS`) of each field but ``scratch``."""
    return [_BUFFERS.index(getattr(state, f).dtype.type) for f in state._fields[:-1]]


def views(state: GeneratorState, packed: PackedState) -> GeneratorState:
    """``state``'s fields as views of ``packed``'s buffers (its ``scratch`` kept)."""
    buffers = (packed.floats, packed.ints, packed.flags)
    out: dict[str, Any] = {}
    for k, (name, kind) in enumerate(zip(state._fields[:-1], _kinds(state), strict=True)):
        shape = getattr(state, name).shape
        start = int(packed.layout[k, 0])
        out[name] = buffers[kind][start : start + int(np.prod(shape))].reshape(shape)
    return state._replace(**out)


def pack(state: GeneratorState) -> tuple[GeneratorState, PackedState]:
    """Copy ``state`` into buffers; returns the state as views of them, and the buffers."""
    fields = state._fields[:-1]  # all but scratch
    layout = np.zeros((len(fields), 4), dtype=np.int64)
    sizes = [0, 0, 0]
    for k, (name, kind) in enumerate(zip(fields, _kinds(state), strict=True)):
        array = getattr(state, name)
        layout[k, 0] = sizes[kind]
        layout[k, 1 : 1 + array.ndim] = array.shape
        layout[k, 1 + array.ndim :] = 1
        sizes[kind] += array.size
    buffers: list[NDArray[Any]] = [
        np.empty(n, dtype=t) for n, t in zip(sizes, _BUFFERS, strict=True)
    ]
    floats, ints, flags = buffers
    packed = PackedState(floats, ints, flags, layout)
    out = views(state, packed)
    for name in fields:
        getattr(out, name)[...] = getattr(state, name)
    return out, packed


def stack(
    states: list[GeneratorState], packs: list[PackedState]
) -> tuple[PackedState, list[PackedState]]:
    """Lay several packed states end to end in one set of buffers.

    Returns:
        ``(stacked, parts)``: the buffers with ``layout (n_states, n_fields, 4)`` (offsets
        into the joint buffers), and each state's own :class:`PackedState` as slices of
        them (writes through either reach the same memory).
    """
    kinds = np.array(_kinds(states[0]))
    joint = [np.concatenate([p[b] for p in packs]) for b in range(3)]
    layouts = np.stack([p.layout for p in packs]).copy()
    parts: list[PackedState] = []
    starts = [0, 0, 0]
    for e, p in enumerate(packs):
        layouts[e, :, 0] += np.array(starts)[kinds]
        sizes = [p[b].shape[0] for b in range(3)]
        slices = [joint[b][starts[b] : starts[b] + sizes[b]] for b in range(3)]
        parts.append(PackedState(slices[0], slices[1], slices[2], p.layout))
        starts = [a + n for a, n in zip(starts, sizes, strict=True)]
    floats, ints, flags = joint
    return PackedState(floats, ints, flags, layouts), parts


def _pointer_at(typingctx: Any, address: Any) -> Any:
    """The ``void *`` at an integer address (a numba intrinsic: compiled code only)."""

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.inttoptr(args[0], cgutils.voidptr_t)

    return types.voidptr(address), codegen


_pointer = cast("Callable[[int], Any]", intrinsic(_pointer_at))


# A field's view is made with numba.carray on the buffer's memory: 2 ns, where a slice and
# a reshape take 50 ns, and it carries no reference count (numba counts one per array
# passed to a call, and the state is 23 arrays). Such a view borrows the buffer: it is
# valid while the buffer is, which a compiled call's arguments are throughout the call.
@jit(inline=True)
def _v1(buf: NDArray[T], layout: IntArray, k: int) -> NDArray[T]:
    start = buf.ctypes.data + layout[k, 0] * buf.itemsize
    return carray(_pointer(start), (layout[k, 1],), buf.dtype)


@jit(inline=True)
def _v2(buf: NDArray[T], layout: IntArray, k: int) -> NDArray[T]:
    start = buf.ctypes.data + layout[k, 0] * buf.itemsize
    return carray(_pointer(start), (layout[k, 1], layout[k, 2]), buf.dtype)


@jit(inline=True)
def _v3(buf: NDArray[T], layout: IntArray, k: int) -> NDArray[T]:
    start = buf.ctypes.data + layout[k, 0] * buf.itemsize
    shape = (layout[k, 1], layout[k, 2], layout[k, 3])
    return carray(_pointer(start), shape, buf.dtype)


@jit
def unpack(
    floats: FloatArray, ints: IntArray, flags: BoolArray, layout: IntArray, scratch: FloatArray
) -> GeneratorState:
    """The :class:`GeneratorState` whose arrays are views of the buffers (see :func:`pack`).

    The views borrow the buffers (they hold no reference to them): use them while the
    buffers live, as a compiled call does with its arguments.
    """
    return GeneratorState(
        _v2(floats, layout, 0),  # par
        _v2(ints, layout, 1),  # ipar
        _v1(floats, layout, 2),  # glob
        _v2(floats, layout, 3),  # hist
        _v1(ints, layout, 4),  # hist_len
        _v1(floats, layout, 5),  # delta
        _v1(floats, layout, 6),  # d
        _v1(ints, layout, 7),  # slot
        _v2(ints, layout, 8),  # cache_len
        _v3(floats, layout, 9),  # cache_hist
        _v3(floats, layout, 10),  # cache_scaled
        _v3(floats, layout, 11),  # cache_coef
        _v3(ints, layout, 12),  # cache_index
        _v2(ints, layout, 13),  # cache_terms
        _v3(floats, layout, 14),  # cache_b
        _v1(ints, layout, 15),  # cache_next
        _v1(floats, layout, 16),  # total
        _v1(ints, layout, 17),  # inputs
        _v1(floats, layout, 18),  # m_e
        _v1(flags, layout, 19),  # active
        _v2(floats, layout, 20),  # lin
        _v1(ints, layout, 21),  # lin_age
        scratch,
    )
