"""Train a Stable-Baselines3 agent on ``sgreward/PathGrid-v0`` with the SGR reward.

The paper's path-learning grid (section 4) wrapped in :class:`sgreward.gym.reward.SGRReward`:
the agent learns from ``r = r_EX + M*`` (Eq. 31), ``r_EX`` being the env's step and goal
reward (Eq. 29) and ``M*`` what SGR makes of the vibration, temperature and collision
sensors (Eqs. 1-17). Needs the optional extra: ``pip install 'sgreward[sb3]'`` (on a
CPU-only machine, torch's CPU wheel first). Stable-Baselines3 is imported inside the
functions only, so ``import sgreward`` never needs it.

Run ``python examples/sb3_pathgrid.py`` for a full run (DQN, 30,000 steps, a few minutes
on a CPU), or ``--algo PPO``. It shows the plumbing, not a solved task: at this budget
neither DQN nor PPO (gamma 0.99 or 0.999) learned the path in our runs; the greedy policy
stays on the start square. With SGR's hazard penalties the ideal 16-move path returns about
-7.4, while bumping into the start square's walls costs -0.05 per step (-5 discounted at
gamma 0.99 with timeout bootstrapping), so the goal only pays off with a longer horizon
and far more exploration than a few hundred episodes give. The tabular agent of
``sgreward reproduce`` is the reference for learning curves.
"""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium as gym
import numpy as np

import sgreward.envs  # noqa: F401  (registers sgreward/PathGrid-v0)
from sgreward import RewardGenerator, paper_config
from sgreward.envs import square_name
from sgreward.gym import SGRReward

ENV_ID = "sgreward/PathGrid-v0"


def make_env(integration: str = "logarithmic") -> SGRReward:
    """PathGrid with the paper's config; ``"weighted_average"`` gives PrevSGR (Eq. 30)."""
    generator = RewardGenerator.from_config(paper_config(), integration)
    return SGRReward(gym.make(ENV_ID), generator, mode="add")


def recorder() -> Any:
    """A callback that keeps every step's reward and ``info["sgr"]`` (single env)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class SGRRecorder(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.rewards: list[float] = []
            self.sgr: list[dict[str, Any] | None] = []
            self.episodes = 0
            self.goals = 0

        def _on_step(self) -> bool:
            info = self.locals["infos"][0]
            self.rewards.append(float(self.locals["rewards"][0]))
            self.sgr.append(info.get("sgr"))
            if self.locals["dones"][0]:
                self.episodes += 1
                self.goals += int(bool(info.get("is_goal", False)))
            return True

    return SGRRecorder()


def train(total_timesteps: int, seed: int = 0, algo: str = "DQN", **kwargs: Any) -> tuple[Any, Any]:
    """Train ``algo`` (``"DQN"`` or ``"PPO"``) on the SGR-wrapped PathGrid.

    Args:
        total_timesteps: Environment steps.
        seed: Seeds the agent and the environment.
        algo: ``"DQN"`` or ``"PPO"``.
        **kwargs: Passed to the algorithm (they override the defaults below).

    Returns:
        ``(model, recorder)``: the trained model and the callback holding each step's
        reward, ``info["sgr"]`` and the episode and goal counts.
    """
    from stable_baselines3 import DQN, PPO

    env = make_env()
    callback = recorder()
    if algo == "DQN":
        params: dict[str, Any] = {
            "learning_starts": min(1000, total_timesteps // 4),
            "exploration_fraction": 0.5,
            "target_update_interval": 500,
            "train_freq": 4,
            "buffer_size": 50_000,
            "learning_rate": 1e-3,
            "gamma": 0.99,
        }
        params.update(kwargs)
        model: Any = DQN("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **params)
    elif algo == "PPO":
        params = {"n_steps": 256, "batch_size": 64, "gamma": 0.99}
        params.update(kwargs)
        model = PPO("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **params)
    else:
        raise ValueError(f"algo must be 'DQN' or 'PPO', got {algo!r}")
    model.learn(total_timesteps=total_timesteps, callback=callback)
    return model, callback


def greedy_path(model: Any, max_steps: int = 40) -> tuple[list[str], bool]:
    """Follow the deterministic policy from the start; returns (squares, reached goal)."""
    env = gym.make(ENV_ID)
    obs, _ = env.reset(seed=0)
    path = [square_name((int(obs[0]), int(obs[1])))]
    for _ in range(max_steps):
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(int(np.asarray(action)))
        path.append(info["square"])
        if terminated or truncated:
            return path, bool(info["is_goal"])
    return path, False


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", choices=("DQN", "PPO"), default="DQN")
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    model, rec = train(args.steps, args.seed, args.algo)
    sgr = [s["reward"] for s in rec.sgr if s is not None]
    print(
        f"{args.algo}: {args.steps} steps, {rec.episodes} episodes, {rec.goals} reached the "
        f"goal; mean SGR reward M* per step {np.mean(sgr):.3f}"
    )
    path, reached = greedy_path(model)
    print(f"greedy path ({'reaches' if reached else 'does not reach'} the goal): {' '.join(path)}")


if __name__ == "__main__":
    main()
