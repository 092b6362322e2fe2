"""Vector envs: SGRReward inside Sync/AsyncVectorEnv, SGRVectorReward, autoreset."""

from __future__ import annotations

import functools
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv

import sgreward
import sgreward.envs
from _support import assert_state_equal
from sgreward import (
    ConfigError,
    RewardGenerator,
    SensorInputError,
    paper_config,
)
from sgreward.core import stacked
from sgreward.gym import SGRReward, SGRVectorReward, make_sgr_env

gym.register_envs(sgreward)

ENV_ID = sgreward.envs.ENV_ID
N_ENVS = 3
MAX_STEPS = (5, 6, 7)  # short, unequal episodes: the sub-envs autoreset at different steps
SEED = 7


def plain_env(max_steps: int = MAX_STEPS[0]) -> gym.Env[Any, Any]:
    return gym.make(ENV_ID, max_steps=max_steps)


PLAIN = [functools.partial(plain_env, m) for m in MAX_STEPS]
SGR = [functools.partial(make_sgr_env, ENV_ID, max_steps=m) for m in MAX_STEPS]


def generator() -> RewardGenerator:
    return RewardGenerator.from_config(paper_config())


@pytest.fixture(scope="module")
def actions() -> np.ndarray:
    return np.random.default_rng(0).integers(0, 4, size=(20, N_ENVS))


def run_vector(
    envs: Any, actions: np.ndarray
) -> tuple[np.ndarray, list[dict[str, Any]], np.ndarray]:
    envs.reset(seed=SEED)
    rewards, infos, dones = [], [], []
    for a in actions:
        _, r, term, trunc, info = envs.step(a)
        rewards.append(np.asarray(r, dtype=np.float64))
        infos.append(info)
        dones.append(np.asarray(term) | np.asarray(trunc))
    envs.close()
    return np.array(rewards), infos, np.array(dones)


def run_single(i: int, actions: np.ndarray) -> list[float | None]:
    """Sub-env ``i`` alone, with next-step autoreset done by hand (None: the reset step)."""
    env = SGR[i]()
    env.reset(seed=SEED + i)
    out: list[float | None] = []
    pending_reset = False
    for a in actions[:, i]:
        if pending_reset:
            env.reset()
            out.append(None)
            pending_reset = False
            continue
        _, r, term, trunc, _ = env.step(int(a))
        out.append(float(r))
        pending_reset = term or trunc
    return out


@pytest.fixture(scope="module")
def single_rewards(actions: np.ndarray) -> np.ndarray:
    per_env = [run_single(i, actions) for i in range(N_ENVS)]
    return np.array([[0.0 if r is None else r for r in col] for col in zip(*per_env, strict=True)])


@pytest.fixture(scope="module")
def vector_run(actions: np.ndarray) -> tuple[np.ndarray, list[dict[str, Any]], np.ndarray]:
    return run_vector(SGRVectorReward(SyncVectorEnv(PLAIN), generator), actions)


def test_vector_wrapper_equals_single_envs(
    vector_run: tuple[np.ndarray, list[dict[str, Any]], np.ndarray], single_rewards: np.ndarray
) -> None:
    rewards, infos, dones = vector_run
    np.testing.assert_array_equal(rewards, single_rewards)
    assert (rewards < -0.06).any(), "some steps should be dangerous"
    assert dones.sum() >= N_ENVS * 2, "every sub-env should autoreset"
    # The step after an episode ended is the reset step: reward 0, SGR skipped.
    for t in range(1, len(infos)):
        for i in np.flatnonzero(dones[t - 1]):
            assert rewards[t, i] == 0.0
            assert not infos[t]["_sgr"][i]


def test_sgr_reward_in_sync_vector_env_equals_single(
    actions: np.ndarray,
    single_rewards: np.ndarray,
    vector_run: tuple[np.ndarray, list[dict[str, Any]], np.ndarray],
) -> None:
    rewards, infos, _ = run_vector(SyncVectorEnv(SGR), actions)
    np.testing.assert_array_equal(rewards, single_rewards)
    # SGRVectorReward lays out info["sgr"] exactly as the vector env batches SGRReward's.
    for batched, ours in zip(infos, vector_run[1], strict=True):
        assert ("sgr" in batched) == ("sgr" in ours)
        if "sgr" in batched:
            assert data_equivalence(batched["sgr"], ours["sgr"], exact=True)
            np.testing.assert_array_equal(batched["_sgr"], ours["_sgr"])


def test_sgr_reward_in_async_vector_env_equals_single(
    actions: np.ndarray, single_rewards: np.ndarray
) -> None:
    # "spawn" builds each sub-env in a fresh interpreter: the factory must pickle.
    envs = AsyncVectorEnv(SGR, context="spawn")
    rewards, infos, _ = run_vector(envs, actions)
    np.testing.assert_array_equal(rewards, single_rewards)
    assert any("sgr" in info for info in infos)


def test_vector_wrapper_on_async_env(actions: np.ndarray, single_rewards: np.ndarray) -> None:
    envs = SGRVectorReward(AsyncVectorEnv(PLAIN), generator)
    rewards, _, _ = run_vector(envs, actions[:8])
    np.testing.assert_array_equal(rewards, single_rewards[:8])


def test_same_step_autoreset_reads_final_info(
    actions: np.ndarray, vector_run: tuple[np.ndarray, list[dict[str, Any]], np.ndarray]
) -> None:
    envs = SGRVectorReward(SyncVectorEnv(PLAIN, autoreset_mode=AutoresetMode.SAME_STEP), generator)
    envs.reset(seed=SEED)
    # Without the next-step reset steps, sub-env i just sees its actions in order.
    singles = []
    for i in range(N_ENVS):
        env = SGR[i]()
        env.reset(seed=SEED + i)
        col = []
        for a in actions[:, i]:
            _, r, term, trunc, _ = env.step(int(a))
            col.append(float(r))
            if term or trunc:
                env.reset()
        singles.append(col)
    got = np.array([envs.step(a)[1] for a in actions])
    np.testing.assert_array_equal(got, np.array(singles).T)


def test_replace_mode_and_reset_generator(actions: np.ndarray) -> None:
    envs = SGRVectorReward(SyncVectorEnv(PLAIN), generator, mode="replace", reset_generator=True)
    rewards, infos, _dones = run_vector(envs, actions)
    for t, info in enumerate(infos):
        if "sgr" in info:
            mask = info["_sgr"]
            np.testing.assert_array_equal(rewards[t][mask], info["sgr"]["reward"][mask])
            assert (rewards[t][~mask] == 0.0).all()
    # reset_generator: every sub-env restarts from a fresh generator after each episode.
    assert all(len(g.sensors[0].history) <= 100 for g in envs.generators)


def test_generators_argument_checks() -> None:
    with pytest.raises(ConfigError, match="one generator per sub-environment"):
        SGRVectorReward(SyncVectorEnv([plain_env] * 2), generator())  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="got 1 generators for 2"):
        SGRVectorReward(SyncVectorEnv([plain_env] * 2), [generator()])
    shared = generator()
    with pytest.raises(ConfigError, match="same generator object"):
        SGRVectorReward(SyncVectorEnv([plain_env] * 2), [shared, shared])
    with pytest.raises(ConfigError, match="mode must be"):
        SGRVectorReward(SyncVectorEnv([plain_env] * 2), generator, mode="sum")  # type: ignore[arg-type]
    envs = SGRVectorReward(SyncVectorEnv([plain_env] * 2), [generator(), generator()])
    assert len(envs.generators) == 2


class DropSensors(gym.Wrapper[Any, Any, Any, Any]):
    def step(self, action: Any) -> Any:
        obs, r, term, trunc, info = self.env.step(action)
        info = {k: v for k, v in info.items() if k != "sensors"}
        return obs, r, term, trunc, info


def test_missing_block_names_sub_env_and_step() -> None:
    envs = SGRVectorReward(SyncVectorEnv([plain_env, lambda: DropSensors(plain_env())]), generator)
    envs.reset(seed=0)
    with pytest.raises(
        SensorInputError, match=r"sub-env 1, step 1 of its episode \(vector step 1\)"
    ):
        envs.step(np.array([1, 1]))


def test_malformed_block_names_sub_env() -> None:
    class BadBlock(gym.Wrapper[Any, Any, Any, Any]):
        def step(self, action: Any) -> Any:
            obs, r, term, trunc, info = self.env.step(action)
            info = dict(info)
            info["sensors"] = np.full_like(info["sensors"], np.inf)
            return obs, r, term, trunc, info

    envs = SGRVectorReward(SyncVectorEnv([plain_env, lambda: BadBlock(plain_env())]), generator)
    envs.reset(seed=0)
    with pytest.raises(SensorInputError, match=r"sub-env 1.*'vibration' input 0 is inf"):
        envs.step(np.array([1, 1]))


def test_wrapper_pickles_for_async() -> None:
    import pickle

    env = SGRReward(plain_env(), generator())
    assert isinstance(pickle.loads(pickle.dumps(env)), SGRReward)


def test_a_bad_block_leaves_every_sub_generator_unchanged():
    envs = gym.make_vec("sgreward/PathGrid-v0", num_envs=3, vectorization_mode="sync")
    wrapped = SGRVectorReward(envs, lambda: RewardGenerator.from_config(paper_config()))
    wrapped.reset(seed=0)
    wrapped.step(np.array([1, 1, 1]))
    before = [g.learned_state() for g in wrapped.generators]
    good = np.column_stack([np.full(100, 2.0), np.full(100, 20.0), np.zeros(100)])
    bad = good.copy()
    bad[7, 0] = np.nan
    with pytest.raises(SensorInputError, match="input 7"):
        wrapped._evaluate_batch([good, good, bad])
    for g, b in zip(wrapped.generators, before, strict=True):
        assert_state_equal(b, g.learned_state())
    envs.close()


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


def first_row(obs: Any, info: dict[str, Any]) -> np.ndarray:
    """A sensors callable: the step's first input as one (n_sensors,) reading."""
    return np.asarray(info["sensors"], dtype=np.float64)[0]


def test_async_vector_factories_accept_partial_of_make_sgr_env() -> None:
    factory = partial(make_sgr_env, ENV_ID, sensors=first_row)
    envs = gym.vector.SyncVectorEnv([factory] * 2)
    envs.reset(seed=0)
    _, _, _, _, infos = envs.step(np.array([1, 1]))
    np.testing.assert_array_equal(infos["sgr"]["n_inputs"], [1, 1])
    envs.close()


CONFIG = sgreward.paper_config()


def test_vector_wrapper_refuses_a_missing_block_like_the_single_wrapper():
    from gymnasium.vector import SyncVectorEnv

    from sgreward.gym import SGRVectorReward

    class NoSensors(gym.Wrapper):
        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            return obs, reward, terminated, truncated, {**info, "sensors": None}

    envs = SyncVectorEnv(
        [
            lambda: NoSensors(gym.make("sgreward/PathGrid-v0")),
            lambda: gym.make("sgreward/PathGrid-v0"),
        ]
    )
    wrapped = SGRVectorReward(envs, lambda: RewardGenerator.from_config(CONFIG))
    wrapped.reset(seed=0)
    with pytest.raises(SensorInputError, match=r"sub-env 0.*info\['sensors'\] is None"):
        wrapped.step(np.array([1, 1]))
