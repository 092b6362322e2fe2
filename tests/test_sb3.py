"""The conventions RL users rely on: SGRReward and SGRVectorReward under Gymnasium and SB3."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import sgreward
from sgreward import RewardGenerator, paper_config
from sgreward.gym import SGRReward

gym.register_envs(sgreward)
ENV_ID = "sgreward/PathGrid-v0"
ANSI = {"render_mode": "ansi"}  # SB3's make_vec_env asks for rgb_array otherwise


def generator() -> RewardGenerator:
    return RewardGenerator.from_config(paper_config())


def test_sb3_make_vec_env_with_one_generator_gives_each_sub_env_its_own() -> None:
    from stable_baselines3.common.env_util import make_vec_env

    gen = generator()
    with pytest.warns(UserWarning, match="gets a copy"):
        venv = make_vec_env(
            ENV_ID,
            n_envs=3,
            env_kwargs=ANSI,
            wrapper_class=SGRReward,
            wrapper_kwargs={"generator": gen},
        )
    gens = venv.get_attr("generator")
    assert len({id(g) for g in gens}) == 3
    venv.reset()
    venv.step(np.array([1, 1, 1]))
    histories = [g.state.hist_len.copy() for g in gens]
    assert all((h == histories[0]).all() for h in histories)  # each learned once per step


def sb3_vec_env(n_envs: int) -> Any:
    """SB3's make_vec_env of PathGrid in SGRReward, each sub-env a generator of the config."""
    from stable_baselines3.common.env_util import make_vec_env

    return make_vec_env(
        ENV_ID,
        n_envs=n_envs,
        env_kwargs=ANSI,
        wrapper_class=SGRReward,
        wrapper_kwargs={"generator": paper_config()},
    )


def test_sb3_freeze_save_and_load_every_workers_generator(tmp_path: Path) -> None:
    from sgreward.sb3 import freeze_generators, load_generators, save_generators

    venv = sb3_vec_env(2)
    venv.reset()
    for _ in range(3):
        venv.step(np.array([1, 3]))
    freeze_generators(venv)
    assert all(g.frozen for g in venv.get_attr("generator"))
    venv.env_method("unfreeze")
    paths = save_generators(venv, tmp_path / "gens")
    assert [p.name for p in paths] == ["generator_0.npz", "generator_1.npz"]
    saved = [g.learned_state() for g in venv.get_attr("generator")]
    venv.step(np.array([0, 0]))
    load_generators(venv, tmp_path / "gens")
    for before, gen in zip(saved, venv.get_attr("generator"), strict=True):
        np.testing.assert_array_equal(
            before["vibration"]["history"], gen.learned_state()["vibration"]["history"]
        )
    with pytest.raises(FileNotFoundError, match=r"generator_0\.npz"):
        load_generators(venv, tmp_path / "nowhere")


def test_sb3_checkpoint_callback_saves_the_generators_beside_the_model(tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    from sgreward.sb3 import SGRCheckpointCallback, load_generators

    venv = sb3_vec_env(2)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, n_epochs=1, seed=0)
    callback = SGRCheckpointCallback(save_freq=8, save_path=str(tmp_path), name_prefix="ppo")
    model.learn(32, callback=callback)
    assert (tmp_path / "ppo_16_steps.zip").is_file()
    assert (tmp_path / "ppo_sgr_16_steps" / "generator_1.npz").is_file()
    load_generators(venv, tmp_path / "ppo_sgr_16_steps")


def test_the_logger_callback_logs_the_envs_own_episode_return() -> None:
    from sgreward.sb3 import SGRLoggerCallback

    callback = SGRLoggerCallback()
    env = SGRReward(gym.make(ENV_ID, max_steps=4), generator())
    env.reset(seed=0)
    env_total = sgr_total = 0.0
    for _ in range(4):
        _, _, terminated, truncated, info = env.step(1)
        env_total += info["reward_env"]
        sgr_total += info["reward_sgr"]
        callback.locals = {"infos": [info], "dones": np.array([terminated or truncated])}
        callback._on_step()
    means = callback.means()
    assert means["sgr/ep_env_return"] == pytest.approx(env_total)
    assert means["sgr/ep_sgr_return"] == pytest.approx(sgr_total)
