"""The learning record of the branch actions: one kernel for both training loops.

:class:`~sgreward.experiment.probes.BranchRecorder` keeps the last ``k`` rewards and
evaluations received at each branch action during learning (the ``last_trials`` reading of
Tables 4-7). The Python loop (through :meth:`BranchRecorder.record`) and the compiled loop
(:mod:`sgreward.experiment.compiled`) both write them with :func:`record_step`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from sgreward._jit import jit

__all__ = ["RecorderArrays", "record_step"]


class RecorderArrays(NamedTuple):
    """The ring buffers of a :class:`~sgreward.experiment.probes.BranchRecorder`.

    Attributes:
        slot: ``(n_states, n_actions)``: the recording slot of a (state, action), or -1.
        reward: ``(n_slots, k)``: rewards received.
        evaluations: ``(n_slots, k, n_sensors)``: ``M_E`` per sensor (Eq. 12).
        active: ``(n_slots, k, n_sensors)``: the active masks (Eq. 11).
        seen: ``(n_slots,)``: how often each slot's action was taken.
    """

    slot: NDArray[np.int64]
    reward: NDArray[np.float64]
    evaluations: NDArray[np.float64]
    active: NDArray[np.bool_]
    seen: NDArray[np.int64]


@jit
def record_step(
    rec: RecorderArrays,
    state: int,
    action: int,
    reward: float,
    m_e: NDArray[np.float64],
    active: NDArray[np.bool_],
) -> None:
    """Record one step of learning; a no-op unless ``(state, action)`` is a branch action.

    Args:
        rec: The recorder's arrays (changed in place).
        state: State index ``row * n_cols + col``.
        action: The action taken.
        reward: The reward received.
        m_e: ``M_E`` per sensor, shape ``(n_sensors,)``; empty for a manual design.
        active: The active mask, shape ``(n_sensors,)``; empty for a manual design.
    """
    slot = rec.slot[state, action]
    if slot < 0:
        return
    pos = rec.seen[slot] % rec.reward.shape[1]
    rec.reward[slot, pos] = reward
    for i in range(m_e.shape[0]):
        rec.evaluations[slot, pos, i] = m_e[i]
        rec.active[slot, pos, i] = active[i]
    rec.seen[slot] += 1
