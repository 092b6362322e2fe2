"""One action in one compiled call: its inputs read and checked, Eqs. 1-12, Eqs. 13-17.

The generator's batch and streaming APIs and the vector engine call these kernels, which
call the generator step of :mod:`sgreward.core.state` and the integration of
:mod:`sgreward.core.integration`: the same arithmetic as calling those one by one, without
a Python round trip between them.

Input is read with the rules of :class:`sgreward.core.inputs.ReadingRules`, here as a table
``rules (n_sensors, 5)`` = ``(min, max, strict, low, high)``: every input must be finite,
an input outside ``[min, max]`` is counted, and refused where ``strict`` is 1, else
saturated to ``[low, high]``. A kernel that finds a refused input returns before any state
changes; the caller then asks ``ReadingRules`` for the message.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sgreward._jit import jit
from sgreward._types import BoolArray, FloatArray, IntArray
from sgreward.core.integration import integrate_row
from sgreward.core.packed import unpack
from sgreward.core.state import GeneratorState, begin_action, observe_block

__all__ = [
    "begin_packed",
    "evaluate_envs",
    "evaluate_packed",
    "evaluate_rows",
    "observe_packed",
    "observe_rows",
    "read_rows",
]

_MIN, _MAX, _STRICT, _LOW, _HIGH = range(5)


@jit
def read_rows(
    block: NDArray[np.float64],
    rules: NDArray[np.float64],
    rows: NDArray[np.float64],
    clipped: IntArray,
) -> bool:
    """Check ``block (n_inputs, n_sensors)`` and write it by sensor into ``rows``.

    Args:
        block: The inputs, any layout.
        rules: The reading rules, ``(n_sensors, 5)`` (see the module).
        rows: Output ``(n_sensors, n_inputs)``: the inputs, saturated.
        clipped: Output ``(n_sensors,)``: inputs outside ``[min, max]`` per sensor.

    Returns:
        False if an input is refused (``rows`` and ``clipped`` are then undefined).
    """
    for j in range(block.shape[1]):
        clipped[j] = 0
    for t in range(block.shape[0]):
        for j in range(block.shape[1]):
            value = block[t, j]
            if not math.isfinite(value):
                return False
            if value < rules[j, _MIN] or value > rules[j, _MAX]:
                if rules[j, _STRICT] != 0.0:
                    return False
                clipped[j] += 1
                value = min(max(value, rules[j, _LOW]), rules[j, _HIGH])
            rows[j, t] = value
    return True


@jit(inline=True)
def evaluate_rows(
    st: GeneratorState,
    block: NDArray[np.float64],
    rules: NDArray[np.float64],
    trace: FloatArray,
    method: int,
    params: FloatArray,
    clipped: IntArray,
    svr: bool | None,
    linear: bool | None,
    own: bool | None,
) -> tuple[bool, float]:
    """One whole action: read ``block``, start the action, Eqs. 1-12, then ``M*``.

    Args:
        st: The generator's state (changed in place, unless an input is refused).
        block: The action's inputs, ``(n_inputs, n_sensors)``.
        rules: The reading rules (see the module).
        trace: Per-input traces ``(n_sensors, 9, n_inputs)``, or ``(n_sensors, 9, 0)``.
        method: :data:`~sgreward.core.integration.INTEGRATION_CODES` of the integration,
            or -1 for one without a kernel (``M*`` is then NaN: the caller integrates).
        params: The integration's constants, ``(4,)``.
        clipped: Output ``(n_sensors,)``: inputs outside ``[min, max]`` per sensor.
        svr: The state's SVR switch (:func:`sgreward.core.state.switches`).
        linear: Its linear switch.
        own: Its switch of predictors fitted on the action's own inputs.

    Returns:
        ``(accepted, M*)``: ``(False, nan)``, the state untouched, if an input is refused.
    """
    rows = np.empty((block.shape[1], block.shape[0]))
    if not read_rows(block, rules, rows, clipped):
        return False, math.nan
    begin_action(st, svr, linear)
    observe_block(st, rows, trace, svr, linear, own)
    return True, integrate_row(method, params, st.m_e, st.active)


@jit(inline=True)
def observe_rows(
    st: GeneratorState,
    block: NDArray[np.float64],
    rules: NDArray[np.float64],
    trace: FloatArray,
    method: int,
    params: FloatArray,
    clipped: IntArray,
    svr: bool | None,
    linear: bool | None,
    own: bool | None,
) -> tuple[bool, float]:
    """Inputs of an open action (streaming): read ``block``, Eqs. 1-12, then ``M*`` so far.

    ``clipped`` ``(n_sensors,)`` holds the action's counts of inputs outside ``[min, max]``
    so far; the block's are added to them. ``method`` and ``params`` as for
    :func:`evaluate_rows`: ``M*`` of the action as it stands (its value at the last
    input is the action's).

    Returns:
        ``(accepted, M*)``: ``(False, nan)``, the state and ``clipped`` untouched, if an
        input is refused.
    """
    rows = np.empty((block.shape[1], block.shape[0]))
    counts = np.empty(block.shape[1], dtype=np.int64)
    if not read_rows(block, rules, rows, counts):
        return False, math.nan
    observe_block(st, rows, trace, svr, linear, own)
    for j in range(counts.shape[0]):
        clipped[j] += counts[j]
    return True, integrate_row(method, params, st.m_e, st.active)


# ------------------------------------------------------------------ entry points
# The same kernels on a packed state (:mod:`sgreward.core.packed`): what the generator
# calls from Python, a state of 4 arrays and its scratch instead of 22 arrays.
@jit
def evaluate_packed(
    floats: FloatArray,
    ints: IntArray,
    flags: BoolArray,
    layout: IntArray,
    scratch: FloatArray,
    block: NDArray[np.float64],
    rules: NDArray[np.float64],
    trace: FloatArray,
    method: int,
    params: FloatArray,
    clipped: IntArray,
    svr: bool | None,
    linear: bool | None,
    own: bool | None,
) -> tuple[bool, float]:
    """:func:`evaluate_rows` on a packed state."""
    st = unpack(floats, ints, flags, layout, scratch)
    return evaluate_rows(st, block, rules, trace, method, params, clipped, svr, linear, own)


@jit
def observe_packed(
    floats: FloatArray,
    ints: IntArray,
    flags: BoolArray,
    layout: IntArray,
    scratch: FloatArray,
    block: NDArray[np.float64],
    rules: NDArray[np.float64],
    trace: FloatArray,
    method: int,
    params: FloatArray,
    clipped: IntArray,
    begin: bool,
    svr: bool | None,
    linear: bool | None,
    own: bool | None,
) -> tuple[bool, float]:
    """:func:`observe_rows` on a packed state, after ``begin_action`` if ``begin``.

    ``begin``: the action's first input, whose ``begin_action`` the generator deferred to
    it (one compiled call for both); it runs even if the input is then refused.
    """
    st = unpack(floats, ints, flags, layout, scratch)
    if begin:
        begin_action(st, svr, linear)
    return observe_rows(st, block, rules, trace, method, params, clipped, svr, linear, own)


@jit
def begin_packed(
    floats: FloatArray,
    ints: IntArray,
    flags: BoolArray,
    layout: IntArray,
    scratch: FloatArray,
    svr: bool | None,
    linear: bool | None,
) -> None:
    """:func:`sgreward.core.state.begin_action` on a packed state."""
    begin_action(unpack(floats, ints, flags, layout, scratch), svr, linear)


@jit
def evaluate_envs(
    floats: FloatArray,
    ints: IntArray,
    flags: BoolArray,
    layouts: IntArray,
    scratch: FloatArray,
    blocks: NDArray[np.float64],
    stepped: BoolArray,
    rules: NDArray[np.float64],
    methods: IntArray,
    params: FloatArray,
    out: FloatArray,
    clipped: IntArray,
    svr: bool | None,
    linear: bool | None,
    own: bool | None,
) -> int:
    """One action for each of several stacked generators (:func:`~.packed.stack`).

    Every block is read and checked first: a refused input leaves all states untouched.

    Args:
        floats: The stacked buffers (:func:`sgreward.core.packed.stack`).
        ints: Likewise.
        flags: Likewise.
        layouts: ``(n_envs, n_fields, 4)``: each state's layout in them.
        scratch: Work space ``(n_envs, 2, cap)``.
        blocks: The inputs, ``(n_envs, n_inputs, n_sensors)``.
        stepped: Which envs to evaluate, ``(n_envs,)``.
        rules: Each env's reading rules, ``(n_envs, n_sensors, 5)``.
        methods: Each env's integration code (-1: none compiled; ``M*`` is then NaN).
        params: Each env's integration constants, ``(n_envs, 4)``.
        out: Output ``(n_envs, 1 + 2 n_sensors)``: ``M*``, then ``M_E`` and the active
            flags (1.0 or 0.0) per sensor.
        clipped: Output ``(n_envs, n_sensors)``: inputs outside ``[min, max]``.
        svr: The SVR switch, over all envs.
        linear: The linear switch, over all envs.
        own: The switch of predictors fitted on the action's own inputs, over all envs.

    Returns:
        -1, or the first env whose block holds a refused input.
    """
    n_envs, n_in, n_sensors = blocks.shape
    rows = np.empty((n_envs, n_sensors, n_in))
    for e in range(n_envs):
        if stepped[e] and not read_rows(blocks[e], rules[e], rows[e], clipped[e]):
            return e
    trace = np.empty((n_sensors, 9, 0))
    for e in range(n_envs):
        if not stepped[e]:
            continue
        st = unpack(floats, ints, flags, layouts[e], scratch[e])
        begin_action(st, svr, linear)
        observe_block(st, rows[e], trace, svr, linear, own)
        out[e, 0] = integrate_row(methods[e], params[e], st.m_e, st.active)
        for j in range(n_sensors):
            out[e, 1 + j] = st.m_e[j]
            out[e, 1 + n_sensors + j] = 1.0 if st.active[j] else 0.0
    return -1
