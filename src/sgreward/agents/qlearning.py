"""Tabular Q-learning with epsilon-greedy exploration (Eqs. 18-19, Table 1).

The action choice and the update are compiled kernels (:func:`epsilon_greedy`,
:func:`q_update`), so that :class:`QLearningAgent` and the compiled experiment loop
(:mod:`sgreward.experiment.compiled`) run the same code on the same random stream.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from sgreward._jit import jit
from sgreward._validation import check_integer, check_number

__all__ = ["QLearningAgent", "epsilon_greedy", "epsilon_schedule", "greedy_action", "q_update"]


@jit
def greedy_action(row: NDArray[np.float64], rng: Any) -> int:
    """The greedy action, ties broken uniformly at random (one ``integers`` draw on a tie)."""
    best = row.max()
    n_best = 0
    for b in range(row.shape[0]):
        if row[b] == best:
            n_best += 1
    pick = 0 if n_best == 1 else rng.integers(0, n_best)
    for b in range(row.shape[0]):
        if row[b] == best:
            if pick == 0:
                return b
            pick -= 1
    return -1  # unreachable: some entry equals the maximum


@jit
def epsilon_greedy(row: NDArray[np.float64], epsilon: float, rng: Any) -> int:
    """A uniformly random action with probability ``epsilon``, else :func:`greedy_action`.

    Draws: one ``random()``, then one ``integers(0, n_actions)`` when exploring.
    """
    if rng.random() < epsilon:
        return int(rng.integers(0, row.shape[0]))
    return greedy_action(row, rng)


@jit
def q_update(
    q: NDArray[np.float64],
    state: int,
    action: int,
    reward: float,
    next_state: int,
    terminal: bool,
    alpha: float,
    gamma: float,
) -> None:
    """Eq. 18: ``Q(s,a) += alpha [r + gamma max_b Q(s',b) - Q(s,a)]`` (no bootstrap if terminal)."""
    target = reward if terminal else reward + gamma * q[next_state].max()
    q[state, action] += alpha * (target - q[state, action])


def epsilon_schedule(trial: int, start: float = 0.5, decay: float = 0.99) -> float:
    """Eq. 19: ``epsilon = 0.5 * 0.99 ** trial`` (trials counted from 0)."""
    return float(start * decay**trial)


class QLearningAgent:
    """Q-learning on a table of ``n_states x n_actions`` (Eq. 18).

    Choices the paper leaves open: the table starts at ``q_init`` (default 0), the greedy
    action breaks ties uniformly at random, and a terminal transition (the goal) does not
    bootstrap; a truncated trial (200 actions) is not terminal.

    Args:
        n_states: Number of states (grid squares, ``row * n_cols + col``).
        n_actions: Number of actions.
        alpha: Learning rate (Table 1: 0.3).
        gamma: Discount rate (Table 1: 0.99).
        q_init: Initial action value.
        rng: The agent's random stream (exploration and tie-breaking).
    """

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        rng: np.random.Generator,
        alpha: float = 0.3,
        gamma: float = 0.99,
        q_init: float = 0.0,
    ):
        check_integer("QLearningAgent", "n_states", n_states, ge=1)
        check_integer("QLearningAgent", "n_actions", n_actions, ge=1)
        self.alpha = check_number("QLearningAgent", "alpha", alpha, gt=0, le=1)
        self.gamma = check_number("QLearningAgent", "gamma", gamma, ge=0, le=1)
        self.q: NDArray[np.float64] = np.full((n_states, n_actions), float(q_init))
        self.rng = rng

    def greedy(self, state: int) -> int:
        """The greedy action of ``state``, ties broken at random (:func:`greedy_action`)."""
        return int(greedy_action(self.q[state], self.rng))

    def act(self, state: int, epsilon: float) -> int:
        """Epsilon-greedy (:func:`epsilon_greedy`): random with probability ``epsilon``."""
        return int(epsilon_greedy(self.q[state], float(epsilon), self.rng))

    def update(
        self, state: int, action: int, reward: float, next_state: int, terminal: bool
    ) -> None:
        """Eq. 18 (:func:`q_update`)."""
        q_update(
            self.q, state, action, float(reward), next_state, bool(terminal), self.alpha, self.gamma
        )

    def greedy_policy(self) -> NDArray[np.int64]:
        """The deterministic greedy action of every state (ties: the lowest index)."""
        return np.asarray(self.q.argmax(axis=1), dtype=np.int64)
