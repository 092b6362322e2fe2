"""The examples (tiny budgets), and every code block of the docs and the README.

Each page's ```python blocks run in order in one namespace, in an empty folder (a block
marked with a ``<!-- no-test -->`` line just before it is skipped; a ```sh block marked
``<!-- run -->`` runs its ``sgreward`` lines in the same folder), and every block pastes
into an interactive Python: a compound statement ends at the first blank line there, so
code that follows an indented block must come after a blank line.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np
import pytest

from _support import load_example


@pytest.fixture(scope="module")
def frozenlake() -> ModuleType:
    return load_example("frozenlake_sgr")


def test_frozenlake_sgr_reaches_goal(frozenlake: ModuleType) -> None:
    result = frozenlake.run(episodes=100, seed=0, agents=5, eval_episodes=20)
    assert set(result) == {"success_rate_sgr", "success_rate_env"}
    print(f"FrozenLake greedy success: {result}")
    assert result["success_rate_sgr"] >= 0.7
    assert result["success_rate_sgr"] >= result["success_rate_env"]


def test_frozenlake_uses_no_hole_penalty(frozenlake: ModuleType) -> None:
    """Only SGR makes holes bad: the env's own reward there is 0, the probe's M* < 0."""
    from sgreward.gym import SGRReward

    env = frozenlake.make_env()
    probe = frozenlake.DepthProbe(env.unwrapped.desc, np.random.default_rng(0))
    wrapped = SGRReward(env, frozenlake.depth_generator(), sensors=probe, mode="add")
    holes = frozenlake.depth_map(env.unwrapped.desc) == frozenlake.DEPTH_HOLE
    rng = np.random.default_rng(1)
    wrapped.reset(seed=0)
    seen_hole = False
    for _ in range(400):
        obs, reward, terminated, truncated, info = wrapped.step(int(rng.integers(4)))
        sgr = info["sgr"]
        assert reward == sgr["env_reward"] + sgr["reward"]
        if holes[int(obs)]:
            seen_hole = True
            assert sgr["env_reward"] == 0.0
            assert sgr["reward"] < -0.3
        elif int(obs) != 15:
            assert sgr["env_reward"] == 0.0
            assert sgr["reward"] == 0.0
        if terminated or truncated:
            wrapped.reset()
    assert seen_hole


@pytest.mark.parametrize(("algo", "steps"), [("DQN", 300), ("PPO", 128)])
def test_sb3_trains_on_sgr_reward(algo: str, steps: int) -> None:
    pytest.importorskip("stable_baselines3")
    example = load_example("sb3_pathgrid")
    extra: dict[str, Any] = {"n_steps": 64, "batch_size": 32} if algo == "PPO" else {}
    model, rec = example.train(steps, seed=0, algo=algo, **extra)
    assert model.num_timesteps >= steps
    assert len(rec.rewards) >= steps
    assert all(s is not None for s in rec.sgr), "every step must carry info['sgr']"
    for reward, sgr in zip(rec.rewards, rec.sgr, strict=True):
        # SB3's VecEnv stores rewards as float32.
        assert reward == pytest.approx(sgr["env_reward"] + sgr["reward"], abs=1e-6)
    assert any(s["reward"] < 0 for s in rec.sgr), "SGR should have flagged some danger"
    path, _ = example.greedy_path(model, max_steps=5)
    assert path[0] == "4a"
