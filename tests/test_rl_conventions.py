"""The conventions RL users rely on: SGRReward and SGRVectorReward under Gymnasium and SB3."""

from __future__ import annotations

import warnings
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import sgreward
from sgreward import RewardGenerator, paper_config
from sgreward.core import stacked
from sgreward.gym import SGRReward, SGRVectorReward, make_sgr_env

gym.register_envs(sgreward)
ENV_ID = "sgreward/PathGrid-v0"
ANSI = {"render_mode": "ansi"}  # SB3's make_vec_env asks for rgb_array otherwise


def generator() -> RewardGenerator:
    return RewardGenerator.from_config(paper_config())


def first_row(obs: Any, info: dict[str, Any]) -> np.ndarray:
    """A sensors callable: the step's first input as one (n_sensors,) reading."""
    return np.asarray(info["sensors"], dtype=np.float64)[0]


def test_a_reading_of_n_sensors_is_one_input_in_the_wrapper_and_the_generator() -> None:
    env = SGRReward(gym.make(ENV_ID), generator(), sensors=first_row)
    env.reset(seed=0)
    _, _, _, _, info = env.step(1)
    assert info["sgr"]["n_inputs"] == 1
    twin = generator()
    assert twin.evaluate_action(np.array([2.0, 20.0, 0.0])).n_inputs == 1
    assert twin.check_block([2.0, 20.0, 0.0]).shape == (1, 3)


def test_make_sgr_env_takes_sensors_and_weight_and_does_not_pass_them_to_gym_make() -> None:
    env = make_sgr_env(ENV_ID, sensors=first_row, weight=0.5)
    assert env.sensors is first_row
    assert env.weight == 0.5
    env.reset(seed=0)
    _, reward, _, _, info = env.step(1)
    assert info["sgr"]["n_inputs"] == 1
    assert reward == pytest.approx(info["reward_env"] + 0.5 * info["sgr"]["reward"])


def test_weight_cost_mode_and_flat_info_keys() -> None:
    runs = {}
    for mode, weight in [("add", 1.0), ("add", 2.0), ("replace", 2.0), ("cost", 2.0)]:
        env = SGRReward(gym.make(ENV_ID), generator(), mode=mode, weight=weight)  # type: ignore[arg-type]
        env.reset(seed=3)
        runs[mode, weight] = [env.step(a)[1:5:3] for a in (1, 1, 3, 3, 0)]
    for (reward, info), (_, base_info) in zip(runs["add", 2.0], runs["add", 1.0], strict=True):
        m_star = base_info["sgr"]["reward"]
        assert info["reward_sgr"] == 2.0 * m_star
        assert base_info["reward_sgr"] == m_star
        assert reward == info["reward_env"] + 2.0 * m_star
        assert "cost" not in info
    dangerous = 0
    for (reward, info), (_, add) in zip(runs["cost", 2.0], runs["add", 2.0], strict=True):
        assert reward == info["reward_env"] == add["reward_env"]
        assert info["cost"] == -add["reward_sgr"] >= 0.0
        dangerous += info["cost"] > 0
    assert dangerous > 0  # PathGrid's first steps are over dangerous squares
    for (reward, _info), (_, add) in zip(runs["replace", 2.0], runs["add", 2.0], strict=True):
        assert reward == add["reward_sgr"]


def test_a_config_or_a_factory_gives_each_env_its_own_generator() -> None:
    from_config = SGRReward(gym.make(ENV_ID), paper_config())
    from_factory = SGRReward(gym.make(ENV_ID), generator)
    assert isinstance(from_config.generator, RewardGenerator)
    assert from_config.generator is not from_factory.generator


def test_a_generator_already_wrapped_is_copied_with_a_warning() -> None:
    gen = generator()
    first = SGRReward(gym.make(ENV_ID), gen)
    with pytest.warns(UserWarning, match="already used by another SGRReward"):
        second = SGRReward(gym.make(ENV_ID), gen)
    assert first.generator is gen
    assert second.generator is not gen
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        SGRReward(gym.make(ENV_ID), generator())  # a fresh one: no warning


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


def test_the_vector_wrapper_takes_sensors_and_makes_one_compiled_call_per_step(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls = {"stacked": 0, "single": 0}
    evaluate = stacked.StackedGenerators.evaluate

    def counted(self: Any, *args: Any) -> Any:
        calls["stacked"] += 1
        return evaluate(self, *args)

    monkeypatch.setattr(stacked.StackedGenerators, "evaluate", counted)
    single = RewardGenerator.evaluate_action

    def counted_single(self: Any, *args: Any, **kwargs: Any) -> Any:
        calls["single"] += 1
        return single(self, *args, **kwargs)

    monkeypatch.setattr(RewardGenerator, "evaluate_action", counted_single)

    def first_rows(obs: Any, infos: dict[str, Any]) -> np.ndarray:
        return np.asarray(infos["sensors"], dtype=np.float64)[:, 0, :]

    envs = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="sync")
    vec = SGRVectorReward(envs, paper_config(), sensors=first_rows, weight=2.0, mode="cost")
    vec.reset(seed=0)
    _, rewards, _, _, infos = vec.step(np.array([1, 1, 3]))
    assert calls == {"stacked": 1, "single": 0}
    np.testing.assert_array_equal(infos["sgr"]["n_inputs"], [1, 1, 1])
    np.testing.assert_array_equal(rewards, infos["reward_env"])
    np.testing.assert_array_equal(infos["cost"], -2.0 * infos["sgr"]["reward"])


def test_the_stacked_engine_gives_each_generators_own_numbers_bit_for_bit() -> None:
    config = paper_config().with_predictor(kind="linear")
    rng = np.random.default_rng(11)
    alone = [RewardGenerator.from_config(config) for _ in range(4)]
    together = [g.copy() for g in alone]
    engine = stacked.StackedGenerators(together)
    for step in range(40):
        blocks = np.stack(
            [
                np.column_stack([rng.uniform(1, 9, 5), rng.uniform(15, 70, 5), np.zeros(5)])
                for _ in range(4)
            ]
        )
        stepped = rng.random(4) < 0.8
        if step == 20:
            together[2].reset()  # a replaced state is noticed and restacked
            alone[2].reset()
        refused, out, _ = engine.evaluate(blocks, stepped)
        assert refused == -1
        for e in np.flatnonzero(stepped):
            res = alone[e].evaluate_action(blocks[e])
            assert out[e, 0] == res.reward
            np.testing.assert_array_equal(out[e, 1:4], res.evaluations)
    for a, b in zip(alone, together, strict=True):
        np.testing.assert_array_equal(a.state.hist, b.state.hist)
        np.testing.assert_array_equal(a.state.lin, b.state.lin)


def test_a_refused_block_in_a_vector_step_leaves_every_generator_unchanged() -> None:
    gens = [generator() for _ in range(3)]
    engine = stacked.StackedGenerators(gens)
    blocks = np.full((3, 4, 3), 2.0)
    blocks[1, 2, 1] = np.nan
    before = [g.state.hist.copy() for g in gens]
    refused, _, _ = engine.evaluate(blocks, np.ones(3, dtype=bool))
    assert refused == 1
    for b, g in zip(before, gens, strict=True):
        np.testing.assert_array_equal(b, g.state.hist)


def test_async_vector_factories_accept_partial_of_make_sgr_env() -> None:
    factory = partial(make_sgr_env, ENV_ID, sensors=first_row)
    envs = gym.vector.SyncVectorEnv([factory] * 2)
    envs.reset(seed=0)
    _, _, _, _, infos = envs.step(np.array([1, 1]))
    np.testing.assert_array_equal(infos["sgr"]["n_inputs"], [1, 1])
    envs.close()


def test_calibrate_takes_directions_and_picks_the_linear_predictor_for_one_input_actions() -> None:
    rng = np.random.default_rng(2)
    normal = np.column_stack([1.2 + 0.02 * rng.standard_normal(600), rng.uniform(0, 1, 600)])
    config = sgreward.calibrate(
        normal, ["height", "speed"], false_alarm=0.01, inputs_per_action=1, directions="below"
    )
    assert [s.direction for s in config.sensors] == ["below", "below"]
    assert [s.predictor.kind for s in config.sensors] == ["linear", "linear"]
    blocks = sgreward.calibrate(normal, ["height", "speed"], false_alarm=0.01, inputs_per_action=5)
    assert {s.predictor.kind for s in blocks.sensors} <= {"svr", "linear"}  # chosen by the tails
    with pytest.raises(sgreward.ConfigError, match="predictor must be one of"):
        sgreward.calibrate(normal, ["height", "speed"], inputs_per_action=1, predictor="lstm")
