"""SGRReward: check_env, rewards equal the generator's, errors, state, pickling."""

from __future__ import annotations

import pickle
import re
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sgreward
import sgreward.envs
from sgreward import (
    ConfigError,
    RewardGenerator,
    SensorInputError,
    paper_config,
)
from sgreward.gym import SGRReward, make_sgr_env, sgr_info

gym.register_envs(sgreward)

ENV_ID = sgreward.envs.ENV_ID
SGR_KEYS = {"reward", "evaluations", "active", "env_reward", "n_inputs"}


def paper_generator(integration: str | None = None) -> RewardGenerator:
    return RewardGenerator.from_config(paper_config(), integration)


def run_actions(env: gym.Env[Any, Any], actions: list[int], seed: int) -> list[tuple[Any, ...]]:
    """Step through ``actions``, resetting (unseeded) after every episode end."""
    env.reset(seed=seed)
    out = []
    for a in actions:
        step = env.step(a)
        out.append(step)
        if step[2] or step[3]:
            env.reset()
    return out


@pytest.mark.filterwarnings("ignore:.*is different from the unwrapped version")
def test_check_env_without_wrapper() -> None:
    check_env(gym.make(ENV_ID).unwrapped)
    check_env(gym.make(ENV_ID))


@pytest.mark.filterwarnings("ignore:.*is different from the unwrapped version")
@pytest.mark.parametrize("reset_generator", [True, False])
@pytest.mark.parametrize("mode", ["add", "replace"])
def test_check_env_with_wrapper(mode: str, reset_generator: bool) -> None:
    env = SGRReward(gym.make(ENV_ID), paper_generator(), mode=mode, reset_generator=reset_generator)  # type: ignore[arg-type]
    check_env(env)


def test_rewards_equal_generator_on_same_blocks() -> None:
    rng = np.random.default_rng(3)
    actions = [int(a) for a in rng.integers(0, 4, size=60)]
    for integration in ("logarithmic", "weighted_average"):
        wrapped = SGRReward(gym.make(ENV_ID, max_steps=25), paper_generator(integration))
        reference = paper_generator(integration)
        plain = gym.make(ENV_ID, max_steps=25)
        steps_w = run_actions(wrapped, actions, seed=11)
        steps_p = run_actions(plain, actions, seed=11)
        dangerous = 0
        for (obs_w, r_w, term_w, trunc_w, info_w), (obs_p, r_p, term_p, trunc_p, info_p) in zip(
            steps_w, steps_p, strict=True
        ):
            np.testing.assert_array_equal(obs_w, obs_p)
            assert (term_w, trunc_w) == (term_p, trunc_p)
            np.testing.assert_array_equal(info_w["sensors"], info_p["sensors"])
            expected = reference.evaluate_action(info_p["sensors"])
            sgr = info_w["sgr"]
            assert set(sgr) == SGR_KEYS
            assert sgr == sgr_info(expected, r_p)
            assert isinstance(r_w, float)
            assert r_w == r_p + expected.reward  # Eqs. 30-31: r = r_EX + M*
            dangerous += expected.reward < 0
        assert dangerous > 5, "the trajectory should cross dangerous squares"


def test_replace_mode_returns_m_star_alone() -> None:
    env = SGRReward(gym.make(ENV_ID), paper_generator(), mode="replace")
    for _, reward, _, _, info in run_actions(env, [1, 3, 3, 0, 0, 1, 1], seed=0):
        assert reward == info["sgr"]["reward"]
        assert info["sgr"]["env_reward"] == pytest.approx(-0.05)


def test_sensors_callable_and_mapping_blocks() -> None:
    names = paper_config().sensor_names

    def as_mapping(obs: Any, info: dict[str, Any]) -> dict[str, np.ndarray]:
        return {n: info["sensors"][:, j] for j, n in enumerate(names)}

    a = SGRReward(gym.make(ENV_ID), paper_generator(), sensors=as_mapping)
    b = SGRReward(gym.make(ENV_ID), paper_generator())
    actions = [3, 1, 1, 3, 3, 0, 2, 2]
    for sa, sb in zip(run_actions(a, actions, 5), run_actions(b, actions, 5), strict=True):
        assert sa[1] == sb[1]
        assert sa[4]["sgr"] == sb[4]["sgr"]


class NoSensors(gym.Wrapper[Any, Any, Any, Any]):
    def step(self, action: Any) -> Any:
        obs, r, term, trunc, info = self.env.step(action)
        info = dict(info)
        if info.get("steps") == 3:
            del info["sensors"]
        return obs, r, term, trunc, info


def test_missing_block_names_env_and_step() -> None:
    env = SGRReward(NoSensors(gym.make(ENV_ID)), paper_generator())
    env.reset(seed=0)
    env.step(1)
    env.step(1)
    before = env.generator.learned_state()
    with pytest.raises(SensorInputError, match=r"PathGrid-v0 \(PathGridEnv\): step 3 of episode 1"):
        env.step(1)
    assert repr(env.generator.learned_state().keys()) == repr(before.keys())


@pytest.mark.parametrize(
    ("block", "pattern"),
    [
        (np.zeros((100, 2)), r"shape \(100, 2\)"),
        (np.full((10, 3), np.nan), r"sensor 'vibration' input 0 is nan"),
        (np.zeros((0, 3)), "no inputs"),
        (None, r"returned None"),
    ],
)
def test_malformed_block_names_env_and_step(block: Any, pattern: str) -> None:
    env = SGRReward(gym.make(ENV_ID), paper_generator(), sensors=lambda obs, info: block)
    env.reset(seed=0)
    with pytest.raises(SensorInputError) as err:
        env.step(1)
    message = str(err.value)
    assert "SGRReward on sgreward/PathGrid-v0 (PathGridEnv): step 1 of episode 1" in message
    assert re.search(pattern, message), message


def test_bad_arguments() -> None:
    expected = r"mode must be one of add, replace, cost, got 'multiply' \(add: r = r_env"
    with pytest.raises(ConfigError, match=expected):
        SGRReward(gym.make(ENV_ID), paper_generator(), mode="multiply")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"or make_generator\(config\)"):
        SGRReward(gym.make(ENV_ID), 3)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="weight"):
        SGRReward(gym.make(ENV_ID), paper_generator(), weight=-1.0)


def test_generator_state_persists_unless_reset() -> None:
    kept = SGRReward(gym.make(ENV_ID), paper_generator())
    fresh = SGRReward(gym.make(ENV_ID), paper_generator(), reset_generator=True)
    for env in (kept, fresh):
        env.reset(seed=1)
        for a in (1, 1, 3):
            env.step(a)
        env.reset(seed=1)
    assert kept.generator.sensors[0].history.shape[0] == 100  # kept the 3 actions' last H
    assert fresh.generator.sensors[0].history.shape[0] == 0
    # With reset_generator, equal seeds give identical episodes, rewards included.
    first = run_actions(fresh, [1, 1, 3, 3, 0], seed=4)
    second = run_actions(fresh, [1, 1, 3, 3, 0], seed=4)
    assert [s[1] for s in first] == [s[1] for s in second]


def test_pickle_round_trip_continues_identically() -> None:
    env = make_sgr_env(ENV_ID, max_steps=30)
    env.reset(seed=2)
    for a in (1, 1, 3):
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    for a in (3, 3, 0, 0, 3):
        s1, s2 = env.step(a), clone.step(a)
        assert s1[1] == s2[1]
        assert s1[4]["sgr"] == s2[4]["sgr"]


def test_make_sgr_env_config_sources(tmp_path: Any) -> None:
    path = tmp_path / "c.toml"
    path.write_text(sgreward.dump_config(paper_config()), encoding="utf-8")
    env = make_sgr_env(ENV_ID, path, integration="weighted_average")
    assert env.generator.integration.name == "weighted_average"
    with pytest.raises(TypeError, match="config must be"):
        make_sgr_env(ENV_ID, 3)  # type: ignore[arg-type]


def test_spec_remakes_wrapper_with_its_own_generator() -> None:
    env = SGRReward(gym.make(ENV_ID), paper_generator())
    env.reset(seed=0)
    env.step(1)
    spec = env.spec
    assert spec is not None
    assert spec.additional_wrappers[-1].name == "SGRReward"
    remade = gym.make(spec)
    assert isinstance(remade, SGRReward)
    assert remade.generator is not env.generator
    assert remade.generator.sensors[0].history.shape[0] == 0  # as built, not as learned
    assert gym.make(env.spec).generator is not remade.generator  # each access copies


def test_reference_engine_gives_the_same_rewards() -> None:
    from sgreward import make_generator

    fast = SGRReward(gym.make(ENV_ID), make_generator(paper_config(), engine="fast"))
    ref = SGRReward(gym.make(ENV_ID), make_generator(paper_config(), engine="reference"))
    for a, b in zip(run_actions(fast, [1, 1, 3], 0), run_actions(ref, [1, 1, 3], 0), strict=True):
        assert a[1] == pytest.approx(b[1], abs=1e-9)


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


CONFIG = sgreward.paper_config()


# ---------------------------------------------------------------------- 9. wrappers
def test_a_failing_sensor_function_is_named_with_env_episode_and_step():
    def broken(obs, info):
        raise KeyError("lidar")

    env = SGRReward(gym.make("sgreward/PathGrid-v0"), RewardGenerator.from_config(CONFIG), broken)
    env.reset(seed=0)
    with pytest.raises(SensorInputError, match=r"step 1 of episode 1: sensors\(obs, info\) raised"):
        env.step(1)
