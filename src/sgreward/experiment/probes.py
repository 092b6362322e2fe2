"""The branch actions of Tables 4-7: which moves they are, and how they are measured.

Two readings of a label ``((r,c), move)`` (the paper does not say which it means):

* ``"entered"``: ``(r,c)`` is the square the move enters (the robot stands on the main
  corridor at 4b or 4f and moves up or down);
* ``"start"``: ``(r,c)`` is the square where the action starts, ``move`` the move made
  from it (the action "at coordinates (3, b)" of section 4.4).

Two timings of the measurement:

* ``"final_state"``: after learning, each branch action is probed ``probes`` times from
  fresh copies of the design's final state (so measuring never changes learning): the
  move into the branch's first square (:func:`probe_context`), then the branch action,
  with fresh sensor noise (:func:`probe_final_state`);
* ``"last_trials"``: the rewards and evaluations the agent itself received the last
  ``probes`` times it took each branch action during learning (:class:`BranchRecorder`).

A run measures both timings for both label readings; the settings choose which one the
tables and the fidelity score report.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sgreward.envs.maps import MOVES, GridMap, Position, parse_branch_label
from sgreward.envs.path_grid import PathGridEnv, sensor_block
from sgreward.experiment._record import RecorderArrays, record_step
from sgreward.gym.reward import SGRReward
from sgreward.manual import manual_reward

__all__ = [
    "LABEL_READINGS",
    "PROBE_TIMINGS",
    "BranchProbe",
    "BranchRecorder",
    "branch_transition",
    "probe_context",
    "probe_final_state",
    "probe_key",
]

#: Readings of a label ``((r,c), move)``: the square entered, or the square left.
LABEL_READINGS: tuple[str, ...] = ("entered", "start")
#: When the tables' rewards are measured.
PROBE_TIMINGS: tuple[str, ...] = ("final_state", "last_trials")


def probe_key(label_reading: str, timing: str) -> str:
    """The key of one reading's probes in :attr:`RunResult.probes`, e.g. ``"start:final_state"``."""
    return f"{label_reading}:{timing}"


@dataclass(frozen=True)
class BranchProbe:
    """Measurements of one branch action: rewards ``(k,)``, evaluations ``(k, n)``."""

    label: str
    rewards: NDArray[np.float64]
    evaluations: NDArray[np.float64] | None
    active: NDArray[np.bool_] | None


def branch_transition(
    grid: GridMap, label: str, reading: str = "entered"
) -> tuple[Position, Position, int] | None:
    """``(origin, entered, action)`` of a label like ``"((3,b),up)"``; None if off the map.

    Args:
        grid: The map.
        label: The paper's label.
        reading: ``"entered"`` (the label's square is the one entered) or ``"start"``
            (the label's square is the one the action starts on).
    """
    square, action = parse_branch_label(label)
    dr, dc = MOVES[action]
    if reading == "start":
        origin, entered = square, (square[0] + dr, square[1] + dc)
    else:
        origin, entered = (square[0] - dr, square[1] - dc), square
    for pos in (origin, entered):
        if not grid.in_bounds(pos) or grid.is_wall(pos):
            return None
    return origin, entered, action


def probe_context(grid: GridMap, origin: Position, action: int) -> tuple[Position, Position] | None:
    """The move that brings the robot to ``origin`` before a probed branch action.

    Along the ideal path if ``origin`` is on it (and not the start), else straight on from
    the square behind ``origin`` in the branch's direction, if there is one.
    """
    ideal = grid.ideal_path()
    if origin in ideal and ideal.index(origin) > 0:
        return ideal[ideal.index(origin) - 1], origin
    dr, dc = MOVES[action]
    behind = (origin[0] - dr, origin[1] - dc)
    if grid.in_bounds(behind) and not grid.is_wall(behind):
        return behind, origin
    return None


def probe_final_state(
    wrapped: Any,
    grid: GridMap,
    branches: tuple[str, ...],
    probes: int,
    reading: str,
    rng: np.random.Generator,
) -> dict[str, BranchProbe]:
    """Probe each branch action ``probes`` times from copies of the final state.

    Args:
        wrapped: The design's env after learning (:class:`SGRReward` or ``ManualReward``).
        grid: The map.
        branches: The labels.
        probes: Probes per branch action.
        reading: The label reading (:data:`LABEL_READINGS`).
        rng: The probes' own noise (fresh sensor noise; the env's stream is untouched).
    """
    env: PathGridEnv = wrapped.unwrapped
    n_in, duration = env.inputs_per_action, env.collision_duration
    out: dict[str, BranchProbe] = {}
    for label in branches:
        transition = branch_transition(grid, label, reading)
        if transition is None:
            continue
        origin, entered, action = transition
        context = probe_context(grid, origin, action)
        rewards = np.empty(probes)
        evaluations = []
        actives = []
        for k in range(probes):
            block = sensor_block(grid, origin, entered, False, rng, n_in, duration)
            if isinstance(wrapped, SGRReward):
                gen = wrapped.generator.copy()
                gen.begin_episode()  # a probe is a short episode of its own
                if context is not None:
                    gen.evaluate_action(sensor_block(grid, *context, False, rng, n_in, duration))
                res = gen.evaluate_action(block)
                rewards[k] = env.step_reward + res.reward
                evaluations.append(res.evaluations)
                actives.append(res.active)
            else:
                info = {"terrain_to": grid.terrain(entered), "collision": False, "sensors": block}
                rewards[k] = manual_reward(
                    wrapped.variant, env.step_reward, info, rng, wrapped.weights
                )
        out[label] = BranchProbe(
            label,
            rewards,
            np.array(evaluations) if evaluations else None,
            np.array(actives) if actives else None,
        )
    return out


_NO_SENSORS = np.zeros(0)
_NO_MASK = np.zeros(0, dtype=np.bool_)


class BranchRecorder:
    """The last ``k`` rewards (and evaluations) received at each branch action in learning.

    The arrays are filled by the Python training loop (:meth:`record`) and by the compiled
    one, both through :func:`~sgreward.experiment._record.record_step`, so both record alike.

    Attributes:
        slot: ``(n_states, n_actions)``: the recording slot of a (state, action), or -1.
        reward: ``(n_slots, k)`` ring buffers of rewards.
        evaluations: ``(n_slots, k, n_sensors)`` ring buffers of ``M_E``.
        active: ``(n_slots, k, n_sensors)`` ring buffers of the active masks.
        seen: ``(n_slots,)``: how often each slot's action was taken.
    """

    def __init__(self, grid: GridMap, branches: tuple[str, ...], k: int, n_sensors: int):
        self.k = k
        self.n_sensors = n_sensors
        self.slot = np.full((grid.n_rows * grid.n_cols, len(MOVES)), -1, dtype=np.int64)
        self._slots: dict[tuple[str, str], int] = {}
        for reading in LABEL_READINGS:
            for label in branches:
                transition = branch_transition(grid, label, reading)
                if transition is None:
                    continue
                origin, _, action = transition
                state = origin[0] * grid.n_cols + origin[1]
                if self.slot[state, action] < 0:
                    self.slot[state, action] = len(set(self._slots.values()))
                self._slots[(reading, label)] = int(self.slot[state, action])
        n = max(len(set(self._slots.values())), 1)
        self.reward = np.zeros((n, k))
        self.evaluations = np.zeros((n, k, max(n_sensors, 1)))
        self.active = np.zeros((n, k, max(n_sensors, 1)), dtype=np.bool_)
        self.seen = np.zeros(n, dtype=np.int64)

    @property
    def arrays(self) -> RecorderArrays:
        """The ring buffers, as the compiled loop and :func:`record_step` take them."""
        return RecorderArrays(self.slot, self.reward, self.evaluations, self.active, self.seen)

    def record(self, state: int, action: int, reward: float, sgr: dict[str, Any] | None) -> None:
        """Record one step of learning (a no-op unless it is a branch action)."""
        if self.slot[state, action] < 0:
            return
        if sgr is None:
            m_e, active = _NO_SENSORS, _NO_MASK
        else:
            m_e = np.array(list(sgr["evaluations"].values()), dtype=np.float64)
            active = np.array(list(sgr["active"].values()), dtype=np.bool_)
        record_step(self.arrays, state, action, float(reward), m_e, active)

    def probes(self, reading: str) -> dict[str, BranchProbe]:
        """The recorded measurements of each branch under a label reading, oldest first.

        A branch action never taken during learning has no entry.
        """
        out: dict[str, BranchProbe] = {}
        for (r, label), slot in self._slots.items():
            if r != reading or self.seen[slot] == 0:
                continue
            count = int(min(self.seen[slot], self.k))
            order = [(int(self.seen[slot]) - count + i) % self.k for i in range(count)]
            sgr = self.n_sensors > 0
            out[label] = BranchProbe(
                label,
                self.reward[slot, order].copy(),
                self.evaluations[slot, order].copy() if sgr else None,
                self.active[slot, order].copy() if sgr else None,
            )
        return out
