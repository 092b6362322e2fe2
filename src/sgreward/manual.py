"""The paper's hand-designed rewards for the path-learning task (section 4.2).

* Manual1, constant rewards (Eqs. 23-25): -1 for an uneven road, a high temperature, a
  collision; 0 otherwise, judged on the square the action leads to.
* Manual2, rewards linear in the sensor value (Eqs. 26-27) of one input drawn at random
  from the inputs of the next square (the second half of the action's block); the
  collision term stays Eq. 25.

Both are weighted by Eq. 28, ``r = r_EX + 0.3 r_vib + 0.3 r_temp + 0.4 r_coll``, where
``r_EX`` (Eq. 29) is the environment's own reward.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, SupportsFloat

import gymnasium as gym
import numpy as np

from sgreward._validation import check_number, config_error

__all__ = ["ManualReward", "ManualWeights", "manual_reward"]

Variant = Literal["constant", "linear"]


@dataclass(frozen=True)
class ManualWeights:
    """Weights of Eq. 28 and the sensor ranges of Eqs. 26-27 (Table 2)."""

    vibration: float = 0.3
    temperature: float = 0.3
    collision: float = 0.4
    vib_range: tuple[float, float] = (0.0, 10.0)
    temp_range: tuple[float, float] = (0.0, 100.0)

    def __post_init__(self) -> None:
        for name in ("vibration", "temperature", "collision"):
            check_number("ManualWeights", name, getattr(self, name), ge=0)
        for name in ("vib_range", "temp_range"):
            lo, hi = getattr(self, name)
            if not hi > lo:
                raise config_error(
                    "ManualWeights", name, f"{name} must have max > min, got {(lo, hi)}"
                )


def manual_reward(
    variant: Variant,
    r_ex: float,
    info: dict[str, Any],
    rng: np.random.Generator,
    weights: ManualWeights = ManualWeights(),
) -> float:
    """Eq. 28 for one step of :class:`~sgreward.envs.PathGridEnv`.

    Args:
        variant: ``"constant"`` (Manual1, Eqs. 23-25) or ``"linear"`` (Manual2, Eqs. 26-27).
        r_ex: The external reward ``r_EX`` of Eq. 29.
        info: The step's info: ``terrain_to`` ({"uneven", "hot"}), ``collision`` and, for
            ``"linear"``, ``sensors`` (shape ``(n_inputs, 3)``: vibration, temperature,
            collision).
        rng: Draws the input of Manual2.
        weights: Eq. 28's weights and the sensor ranges.

    Returns:
        ``r_{t+1}`` of Eq. 28.
    """
    r_coll = -1.0 if info["collision"] else 0.0  # Eq. 25
    if variant == "constant":
        terrain = info["terrain_to"]
        r_vib = -1.0 if terrain["uneven"] else 0.0  # Eq. 23
        r_temp = -1.0 if terrain["hot"] else 0.0  # Eq. 24
    else:
        block = np.asarray(info["sensors"])
        half = block.shape[0] // 2
        vib = block[half + int(rng.integers(block.shape[0] - half)), 0]
        temp = block[half + int(rng.integers(block.shape[0] - half)), 1]
        lo, hi = weights.vib_range
        r_vib = -(vib - lo) / (hi - lo)  # Eq. 26
        lo, hi = weights.temp_range
        r_temp = -(temp - lo) / (hi - lo)  # Eq. 27
    return float(
        r_ex + weights.vibration * r_vib + weights.temperature * r_temp + weights.collision * r_coll
    )


class ManualReward(gym.Wrapper[Any, Any, Any, Any]):
    """Replace a PathGrid env's reward with Manual1 or Manual2 (Eq. 28).

    Args:
        env: A :class:`~sgreward.envs.PathGridEnv` (or one with the same ``info`` keys).
        variant: ``"constant"`` (Manual1) or ``"linear"`` (Manual2).
        seed: Seed of Manual2's input draw.
        weights: Eq. 28's weights and the sensor ranges.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        variant: Variant = "constant",
        seed: int | np.random.Generator | None = None,
        weights: ManualWeights = ManualWeights(),
    ):
        given: object = variant  # callers without a type checker can pass anything
        if given not in ("constant", "linear"):
            detail = f"variant must be 'constant' or 'linear', got {variant!r}"
            raise config_error("ManualReward", "variant", detail)
        super().__init__(env)
        self.variant: Variant = variant
        self.weights = weights
        self.rng = np.random.default_rng(seed)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step and return Eq. 28's reward; the env's own reward goes to ``info["env_reward"]``."""
        obs, r_ex, terminated, truncated, info = self.env.step(action)
        reward = manual_reward(self.variant, float(r_ex), info, self.rng, self.weights)
        info = dict(info)
        info["env_reward"] = float(r_ex)
        return obs, reward, terminated, truncated, info
