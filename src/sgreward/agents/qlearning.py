"""Tabular Q-learning with epsilon-greedy exploration (Eqs. 18-19, Table 1)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sgreward._validation import check_integer, check_number

__all__ = ["QLearningAgent", "epsilon_schedule"]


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
        """The greedy action, ties broken uniformly at random."""
        row = self.q[state]
        best = np.flatnonzero(row == row.max())
        return int(best[0]) if best.shape[0] == 1 else int(self.rng.choice(best))

    def act(self, state: int, epsilon: float) -> int:
        """Epsilon-greedy: a uniformly random action with probability ``epsilon``."""
        if self.rng.random() < epsilon:
            return int(self.rng.integers(self.q.shape[1]))
        return self.greedy(state)

    def update(
        self, state: int, action: int, reward: float, next_state: int, terminal: bool
    ) -> None:
        """Eq. 18: ``Q(s,a) += alpha [r + gamma max_b Q(s',b) - Q(s,a)]``."""
        target = reward if terminal else reward + self.gamma * float(self.q[next_state].max())
        self.q[state, action] += self.alpha * (target - self.q[state, action])

    def greedy_policy(self) -> NDArray[np.int64]:
        """The deterministic greedy action of every state (ties: the lowest index)."""
        return np.asarray(self.q.argmax(axis=1), dtype=np.int64)
