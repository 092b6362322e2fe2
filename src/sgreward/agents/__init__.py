"""Learning agents used by the paper's experiment."""

from sgreward.agents.qlearning import QLearningAgent, epsilon_schedule

__all__ = ["QLearningAgent", "epsilon_schedule"]
