"""The RL step's fast path: evaluate_reward, last_evaluation and the bound kernels."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from sgreward import PredictorSpec, RewardGenerator, SensorSpec
from sgreward.errors import ActionStateError, SensorInputError
from sgreward.gym import SGRReward


def generator(kind: str = "linear") -> RewardGenerator:
    specs = [
        SensorSpec(
            name=name,
            min=0.0,
            max=hi,
            n=0.05,
            delta0=0.4 * hi,
            beta=0.01,
            s=0.03 * hi,
            k=1.44,
            gamma_t=0.9,
            out_of_range="keep",
            predictor=PredictorSpec(kind=kind, window=3, history=30),  # type: ignore[arg-type]
        )
        for name, hi in (("a", 2.0), ("b", 5.0), ("c", 1.0))
    ]
    return RewardGenerator(specs)


def stream(n: int = 150, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rows = np.abs(1.0 + np.cumsum(rng.normal(0, 0.05, (n, 3)), axis=0))
    rows[rng.random(n) < 0.1] *= 3.0  # some danger, some inputs beyond max
    return rows


@pytest.mark.parametrize("kind", ["linear", "svr", "last"])
def test_evaluate_reward_is_evaluate_actions_reward_and_last_evaluation_its_result(kind):
    fast, full = generator(kind), generator(kind)
    beyond = 0
    for row in stream():
        reward = fast.evaluate_reward(row)
        result = full.evaluate_action(row)
        assert reward == result.reward
        again = fast.last_evaluation()
        assert again.reward == result.reward
        assert again.n_inputs == result.n_inputs
        np.testing.assert_array_equal(again.evaluations, result.evaluations)
        np.testing.assert_array_equal(again.active, result.active)
        np.testing.assert_array_equal(again.clipped, result.clipped)
        beyond += int(result.clipped.sum())
    assert beyond > 0  # the stream reaches beyond max: the counts are compared too


def test_last_evaluation_needs_a_finished_action():
    gen = generator()
    with pytest.raises(ActionStateError, match="finished action"):
        gen.last_evaluation()
    gen.evaluate_reward(np.ones(3))
    gen.begin_action()
    with pytest.raises(ActionStateError):
        gen.last_evaluation()
    gen.observe(np.ones(3))
    assert gen.end_action().n_inputs == 1
    assert gen.last_evaluation().n_inputs == 1
    gen.reset()
    with pytest.raises(ActionStateError):
        gen.last_evaluation()


def test_a_refused_input_leaves_the_fast_path_as_it_was():
    gen = generator()
    for row in stream(40):
        gen.evaluate_reward(row)
    before = gen.last_evaluation()
    with pytest.raises(SensorInputError, match="'b'"):
        gen.evaluate_reward(np.array([1.0, np.nan, 1.0]))
    after = gen.last_evaluation()
    assert after.reward == before.reward
    np.testing.assert_array_equal(after.evaluations, before.evaluations)


def test_blocks_of_any_layout_give_the_bound_kernels_the_same_numbers():
    """The kernels are called without numba's type dispatch on the first call's types:
    blocks that are strided, Fortran-ordered, read-only or of another dtype are made
    C-contiguous float64 first, so every layout gives the same rewards."""
    rows = stream(60)
    layouts = {
        "c": lambda b: b,
        "fortran": np.asfortranarray,
        "strided": lambda b: np.repeat(b, 2, axis=1)[:, ::2],
        "float32": lambda b: b.astype(np.float32),
        "readonly": lambda b: np.lib.stride_tricks.as_strided(b, writeable=False),
    }
    reference = generator()
    expected = [reference.evaluate_action(rows[k : k + 2]).reward for k in range(0, 60, 2)]
    for name, make in layouts.items():
        gen = generator()
        got = [gen.evaluate_action(make(rows[k : k + 2].copy())).reward for k in range(0, 60, 2)]
        if name == "float32":  # rounded inputs: close rewards, from the checked path
            np.testing.assert_allclose(got, expected, atol=1e-5)
        else:
            assert got == expected, name


def test_sgr_reward_builds_last_result_on_demand_as_evaluate_action_made_it():
    env = SGRReward(
        gym.make("CartPole-v1"), generator(), sensors=lambda obs, info: np.abs(obs[:3]) + 0.5
    )
    twin = generator()
    env.reset(seed=0)
    assert env.last_result is None
    for _ in range(30):
        obs, _reward, terminated, truncated, info = env.step(env.action_space.sample())
        expected = twin.evaluate_action(np.abs(obs[:3]) + 0.5)
        assert info["reward_sgr"] == expected.reward
        assert info["sgr"]["evaluations"] == expected.as_dict()
        assert info["sgr"]["n_inputs"] == 1
        result = env.last_result
        assert result is not None
        assert result.reward == expected.reward
        np.testing.assert_array_equal(result.active, expected.active)
        if terminated or truncated:
            env.reset()
            assert env.last_result is None


def test_a_refused_observe_leaves_the_actions_reward_as_it_was():
    """observe computes M* as the action stands; a refused input keeps the one before."""
    gen, twin = generator(), generator()
    rows = stream(30)
    for k in range(0, 30, 3):
        for g in (gen, twin):
            g.begin_action()
            g.observe(rows[k])
            g.observe(rows[k + 1])
        with pytest.raises(SensorInputError):
            gen.observe(np.array([np.inf, 1.0, 1.0]))
        assert gen.end_action().reward == twin.end_action().reward


def test_a_fit_from_the_running_sums_stays_in_slot_0_and_predicts_as_a_cached_one_did():
    """Old code: every action took the next of the 8 cache slots, after a lookup that an RL
    stream never hits: 8 times the memory per sensor for a fit that costs O(L^3)."""
    gen = generator()  # window 3, history 30: fitted from the sums from 12 inputs on
    rows = stream(200)
    for row in rows[:40]:
        gen.evaluate_action(row)
    assert (gen.state.slot == 0).all()
    rotation = gen.state.cache_next.copy()
    twin = gen.copy()
    twin._state.cache_len[:, 1:] = 0  # no other fit to be found: the same rewards
    for row in rows[40:]:
        assert gen.evaluate_reward(row) == twin.evaluate_reward(row)
    assert (gen.state.slot == 0).all()
    np.testing.assert_array_equal(gen.state.cache_next, rotation)  # no slot taken
    saved = gen.state.cache_hist[:, 0, : gen.state.cache_len[0, 0]]
    np.testing.assert_array_equal(saved[:, -1], rows[-2])  # fitted on the history before it


@pytest.mark.parametrize("api", ["observe", "evaluate_reward"])
def test_a_strided_row_after_contiguous_ones_is_read_as_its_values(api):
    """The bound kernels keep their first call's types: a (n_sensors,) row that is a
    strided view (``obs[::2]``) is copied before it reaches them. Before, such a row after
    a contiguous first one was read as contiguous memory: other rewards, silently."""
    gen, twin = generator(), generator()
    rows = stream(60)
    for k, row in enumerate(rows):
        padded = np.full(2 * row.size, 1e3)
        padded[::2] = row
        given = row.copy() if k == 0 else padded[::2]  # the first call: contiguous
        if api == "observe":
            gen.begin_action()
            gen.observe(given)
            twin.begin_action()
            twin.observe(row.copy())
            assert gen.end_action().reward == twin.end_action().reward
        else:
            assert gen.evaluate_reward(given) == twin.evaluate_reward(row.copy())


def _eager(gen: RewardGenerator) -> RewardGenerator:
    """``gen`` with its deferred begin_action run at once (what begin_action did before)."""
    gen.state  # noqa: B018  (reading the state runs it)
    return gen


@pytest.mark.parametrize("kind", ["linear", "svr"])
def test_begin_action_deferred_to_the_first_observe_gives_the_eager_results(kind):
    """begin_action's refit runs in the first observe's compiled call; anything that
    reads or changes the state first (state, freeze, learned_state, ...) runs it before."""
    deferred, eager = generator(kind), generator(kind)
    rows = stream(90)
    for k, row in enumerate(rows):
        for gen in (deferred, eager):
            gen.begin_action()
        _eager(eager)
        assert eager.state.m_e.tolist() == [0.5] * 3  # Eq. 12: every action starts at 0.5
        if k == 40:  # frozen between begin_action and the first input: the refit came first
            for gen in (deferred, eager):
                gen.freeze()
        if k == 60:
            for gen in (deferred, eager):
                gen.unfreeze()
        for gen in (deferred, eager):
            gen.observe(row)
            gen.observe(row * 1.01)
        assert deferred.end_action().reward == eager.end_action().reward
    assert deferred.learned_state().keys() == eager.learned_state().keys()
    for a, b in zip(deferred.state, eager.state, strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_refused_first_input_still_begins_the_action():
    """As when begin_action ran at once: the refit and M_E <- 0.5 happen, the action stays
    open with no input, and the next input is its first."""
    gen, twin = generator(), generator()
    rows = stream(40)
    for row in rows[:30]:
        gen.evaluate_action(row)
        twin.evaluate_action(row)
    gen.begin_action()
    with pytest.raises(SensorInputError):
        gen.observe(np.array([np.nan, 1.0, 1.0]))
    with pytest.raises(ActionStateError, match="before any observe"):
        gen.end_action()
    np.testing.assert_array_equal(gen.state.m_e, [0.5, 0.5, 0.5])
    twin.begin_action()
    _eager(twin)
    gen.observe(rows[30])
    twin.observe(rows[30])
    assert gen.end_action().reward == twin.end_action().reward
