"""RewardGenerator: streaming, batch and the plain reference agree; bad input is atomic."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sgreward
import sgreward.envs
from _support import assert_state_equal, random_blocks
from sgreward import (
    ActionStateError,
    ConfigError,
    PredictorSpec,
    RewardGenerator,
    SensorInputError,
    SensorSpec,
    paper_config,
)
from sgreward.engines._reference import ReferenceGenerator


def run_streaming(gen: RewardGenerator, block: np.ndarray, trace: bool = False):
    gen.begin_action(trace=trace)
    for row in block:
        gen.observe(row)
    return gen.end_action()


@pytest.mark.parametrize("integration", ["logarithmic", "weighted_average"])
def test_streaming_batch_and_reference_agree(paper_config, integration):
    rng = np.random.default_rng(7)
    blocks = random_blocks(rng, 12)
    batch = RewardGenerator.from_config(paper_config, integration)
    stream = RewardGenerator.from_config(paper_config, integration)
    ref = ReferenceGenerator.from_config(paper_config, integration)
    seen_active = False
    for block in blocks:
        b = batch.evaluate_action(block)
        s = run_streaming(stream, block)
        r = ref.evaluate_action(block)
        r_reward, r_ev, r_active = r.reward, r.evaluations, r.active.tolist()
        # Streaming and batch run the same array code: identical numbers.
        assert b.reward == s.reward
        np.testing.assert_array_equal(b.evaluations, s.evaluations)
        np.testing.assert_array_equal(b.active, s.active)
        # The literal per-input reference agrees to 1e-9.
        assert b.reward == pytest.approx(r_reward, abs=1e-9)
        np.testing.assert_allclose(b.evaluations, r_ev, atol=1e-9, rtol=0)
        assert b.active.tolist() == r_active
        seen_active |= bool(b.active.any())
    assert seen_active, "the streams must exercise the dangerous branch"
    for a, c in zip(batch.sensors, ref.sensors, strict=True):
        assert a.delta == pytest.approx(c.delta, abs=1e-9)
        assert a.d == pytest.approx(c.d, abs=1e-9)
        np.testing.assert_array_equal(a.history, np.array(c.history))


def test_traces_match_between_streaming_and_batch(paper_config):
    rng = np.random.default_rng(3)
    blocks = random_blocks(rng, 4)
    a = RewardGenerator.from_config(paper_config)
    b = RewardGenerator.from_config(paper_config)
    for block in blocks:
        ta = a.evaluate_action(block, trace=True).trace
        tb = run_streaming(b, block, trace=True).trace
        assert ta is not None
        assert tb is not None
        for name in ("mu", "threshold", "prediction", "e_m", "e_p", "e_t", "e", "m", "m_e"):
            got = getattr(ta, name)
            assert got.shape == (100, 3), name
            np.testing.assert_array_equal(got, getattr(tb, name), err_msg=name)
    # The last M_E of the trace is the action's evaluation; the first mean is the input.
    res = a.evaluate_action(blocks[0], trace=True)
    assert res.trace is not None
    np.testing.assert_array_equal(res.trace.m_e[-1], res.evaluations)
    np.testing.assert_array_equal(res.trace.mu[0], blocks[0][0])


def test_paper_like_action_evaluation_is_dangerous_where_it_should_be(paper_config):
    gen = RewardGenerator.from_config(paper_config)
    rng = np.random.default_rng(0)
    paved = np.column_stack([2 + 0.5 * rng.uniform(-1, 1, 100), np.full(100, 20.0), np.zeros(100)])
    for _ in range(3):  # learn what normal looks like
        res = gen.evaluate_action(paved)
        assert res.reward == 0.0
        assert not res.active.any()
    hot = paved.copy()
    hot[50:, 1] = 70.0
    res = gen.evaluate_action(hot)
    assert res.active.tolist() == [False, True, False]
    assert res.evaluations[1] < 0.5
    assert res.reward == pytest.approx(-math.log(1 + (1 - res.evaluations[1])))
    assert res.as_dict()["temperature"] == res.evaluations[1]


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 40), st.sampled_from(["svr", "linear", "last"]))
def test_evaluations_in_range_and_streaming_equals_batch(seed, n_inputs, kind):
    specs = [
        SensorSpec("a", 0.0, 10.0, delta0=5.0, predictor=PredictorSpec(kind, window=3, history=20)),
        SensorSpec(
            "b", -1.0, 1.0, delta0=0.0, k=5.0, predictor=PredictorSpec(kind, window=2, history=10)
        ),
    ]
    rng = np.random.default_rng(seed)
    x = RewardGenerator(specs)
    y = RewardGenerator(specs)
    for _ in range(3):
        block = np.column_stack(
            [
                rng.uniform(0, 10, n_inputs) * (rng.random(n_inputs) < 0.8),
                rng.uniform(-1, 1, n_inputs),
            ]
        )
        r1 = x.evaluate_action(block)
        r2 = run_streaming(y, block)
        assert np.all((r1.evaluations >= 0) & (r1.evaluations <= 1))
        assert r1.reward <= 0.0
        assert r1.reward == r2.reward
        np.testing.assert_array_equal(r1.evaluations, r2.evaluations)


def test_same_inputs_same_numbers(paper_config):
    blocks = random_blocks(np.random.default_rng(11), 5)
    outs = []
    for _ in range(2):
        gen = RewardGenerator.from_config(paper_config)
        outs.append([gen.evaluate_action(b).reward for b in blocks])
    assert outs[0] == outs[1]


def test_copy_is_independent(paper_config):
    gen = RewardGenerator.from_config(paper_config)
    blocks = random_blocks(np.random.default_rng(5), 3)
    gen.evaluate_action(blocks[0])
    twin = gen.copy()
    before = gen.learned_state()
    probe = twin.evaluate_action(blocks[1])
    assert_state_equal(before, gen.learned_state())  # probing the copy left the original alone
    assert gen.evaluate_action(blocks[1]).reward == probe.reward  # and the copy was exact


def test_reset_forgets(paper_config):
    gen = RewardGenerator.from_config(paper_config)
    fresh = copy.deepcopy(gen).learned_state()
    for b in random_blocks(np.random.default_rng(1), 2):
        gen.evaluate_action(b)
    gen.reset()
    assert_state_equal(fresh, gen.learned_state())


# ---------------------------------------------------------------- bad input


def _warm(paper_config) -> RewardGenerator:
    gen = RewardGenerator.from_config(paper_config)
    for b in random_blocks(np.random.default_rng(2), 3):
        gen.evaluate_action(b)
    return gen


BAD_BLOCKS = [
    (lambda b: b.__setitem__((17, 1), np.nan), r"sensor 'temperature' input 17 is nan"),
    (lambda b: b.__setitem__((3, 0), np.inf), r"sensor 'vibration' input 3 is inf"),
    (lambda b: b.__setitem__((99, 2), -np.inf), r"sensor 'collision' input 99 is -inf"),
]


@pytest.mark.parametrize(("corrupt", "message"), BAD_BLOCKS)
def test_bad_block_raises_and_leaves_state_untouched(paper_config, corrupt, message):
    gen = _warm(paper_config)
    before = gen.learned_state()
    block = random_blocks(np.random.default_rng(9), 1)[0]
    corrupt(block)
    with pytest.raises(SensorInputError, match=message) as info:
        gen.evaluate_action(block)
    assert info.value.sensor in gen.sensor_names
    assert info.value.index is not None
    assert_state_equal(before, gen.learned_state())


@pytest.mark.parametrize(
    ("block", "message"),
    [
        (np.zeros((100, 2)), r"shape \(100, 2\), expected \(n_inputs, 3\)"),
        (np.zeros(100), r"shape \(100,\)"),
        (np.zeros((0, 3)), "no inputs"),
        ([["a", "b", "c"]], "must be real numbers, got text"),
        ({"vibration": np.zeros(3), "temperature": np.zeros(3)}, "no value for sensor 'collision'"),
        (
            {"vibration": [1.0], "temperature": [1.0], "collision": [0.0], "sonar": [1.0]},
            "unknown sensor 'sonar'",
        ),
        ({"vibration": [1.0, 2.0], "temperature": [1.0], "collision": [0.0]}, "differ in length"),
    ],
)
def test_malformed_blocks(paper_config, block, message):
    gen = _warm(paper_config)
    before = gen.learned_state()
    with pytest.raises(SensorInputError, match=message):
        gen.evaluate_action(block)
    assert_state_equal(before, gen.learned_state())


@pytest.mark.parametrize(
    ("reading", "message"),
    [
        ([1.0, np.nan, 0.0], "sensor 'temperature' is nan"),
        ([1.0, 2.0], r"shape \(2,\), expected \(3,\)"),
        ([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]], "shape"),
        (
            {"vibration": 1.0, "temperature": 20.0, "collision": 0.0, "gps": 3.0},
            "unknown sensor 'gps'",
        ),
        ({"vibration": [1.0, 2.0], "temperature": 20.0, "collision": 0.0}, "must be one number"),
    ],
)
def test_bad_streaming_reading_is_atomic(paper_config, reading, message):
    gen = _warm(paper_config)
    gen.begin_action()
    gen.observe([2.0, 20.0, 0.0])
    before = {k: np.copy(v) for k, v in gen.state._asdict().items()}
    with pytest.raises(SensorInputError, match=message):
        gen.observe(reading)
    assert_state_equal(before, {k: np.copy(v) for k, v in gen.state._asdict().items()})
    gen.observe({"vibration": 2.0, "temperature": 20.0, "collision": 0.0})  # still usable
    assert gen.end_action().n_inputs == 2


def test_streaming_out_of_order(paper_config):
    gen = RewardGenerator.from_config(paper_config)
    with pytest.raises(ActionStateError, match="begin_action"):
        gen.observe([1.0, 2.0, 0.0])
    with pytest.raises(ActionStateError, match="begin_action"):
        gen.end_action()
    gen.begin_action()
    with pytest.raises(ActionStateError, match="twice"):
        gen.begin_action()
    with pytest.raises(ActionStateError, match="end_action"):
        gen.evaluate_action(np.zeros((3, 3)))
    # One rule for both APIs: an action needs at least one input (evaluate_action refuses
    # an empty block); the action stays open, so the robot can still observe and end it.
    with pytest.raises(ActionStateError, match="before any observe"):
        gen.end_action()
    assert gen.in_action
    gen.observe([2.0, 20.0, 0.0])
    assert gen.end_action().n_inputs == 1


def test_generator_construction_errors():
    with pytest.raises(ConfigError, match="at least one sensor"):
        RewardGenerator([])
    with pytest.raises(ConfigError, match="unique"):
        RewardGenerator([SensorSpec("a", 0, 1), SensorSpec("a", 0, 1)])
    with pytest.raises(ConfigError, match="gamma_e must be > 0"):
        RewardGenerator([SensorSpec("a", 0, 1)], gamma_e=0.0)


def test_public_api_is_exported():
    for name in sgreward.__all__:
        assert hasattr(sgreward, name), name


def test_save_and_load_round_trip_bit_for_bit(paper_config, tmp_path):
    gen = _warm(paper_config)
    path = tmp_path / "sgr.npz"
    gen.save(path)
    twin = RewardGenerator.load(path)
    for key, value in gen.state._asdict().items():
        if key == "scratch":  # work space, not learned state: never saved (issue 24)
            continue
        np.testing.assert_array_equal(value, getattr(twin.state, key), err_msg=key)
    assert twin.specs == gen.specs
    assert twin.integration == gen.integration
    block = random_blocks(np.random.default_rng(9), 1)[0]
    a, b = gen.evaluate_action(block), twin.evaluate_action(block)
    assert a.reward == b.reward
    np.testing.assert_array_equal(a.evaluations, b.evaluations)
    (tmp_path / "junk.npz").write_bytes(b"not numpy")
    with pytest.raises(ConfigError, match="not a saved generator"):
        RewardGenerator.load(tmp_path / "junk.npz")


def test_freeze_stops_learning_and_changes_nothing_else(paper_config):
    gen = _warm(paper_config)
    twin = gen.copy()
    gen.freeze()
    assert gen.frozen
    delta, fits, slots = (gen.state.delta.copy(), gen.state.cache_next.copy(),
                          gen.state.slot.copy())  # fmt: skip
    blocks = random_blocks(np.random.default_rng(10), 5)
    for block in blocks:
        result = gen.evaluate_action(block)
        assert np.isfinite(result.reward)
    np.testing.assert_array_equal(gen.state.slot, slots)  # the same fits predict
    assert twin.state.glob[1] == 0.0  # copies made before freezing stay live
    np.testing.assert_array_equal(gen.state.delta, delta)  # Eq. 3 paused
    np.testing.assert_array_equal(gen.state.cache_next, fits)  # no refit
    gen.unfreeze()
    gen.evaluate_action(blocks[0])
    assert not np.array_equal(gen.state.delta, delta)


@pytest.mark.parametrize("level", [1e9, 1e12 - 20.0])
def test_raw_units_svr_far_from_zero_gives_finite_rewards(level):
    """A raw-units SVR sensor whose range lies far from zero (up to the range limit): its
    fits' kernel rounds to positive arguments (0.3.0's solver read past a table of powers
    of 2 on such data, and crashed at 1e12); every reward is finite and in [-1, 0]."""
    sensor = SensorSpec(
        "far", min=level - 10.0, max=level + 10.0, delta0=level,
        predictor=PredictorSpec(units="raw"),
    )  # fmt: skip
    gen = RewardGenerator([sensor])
    rng = np.random.default_rng(5)
    for _ in range(4):
        ev = gen.evaluate_action((level + 0.5 * rng.uniform(-1, 1, 100))[:, None])
        assert math.isfinite(ev.reward)
        assert -1.0 <= ev.reward <= 0.0
        assert np.isfinite(ev.evaluations).all()


def test_a_sensor_named_with_a_newline_is_refused_by_the_generator():
    spec = dataclasses.replace(paper_config().sensors[0], name="x")
    bad = SensorSpec.__new__(SensorSpec)
    for f in dataclasses.fields(SensorSpec):
        object.__setattr__(bad, f.name, getattr(spec, f.name))
    object.__setattr__(bad, "name", "a\nb")
    with pytest.raises(ConfigError, match=r"'a\\nb' must be printable text") as info:
        RewardGenerator([bad])
    assert "'\\n' at position 1" in str(info.value)


CONFIG = sgreward.paper_config()


def test_one_rule_for_empty_actions():
    gen = RewardGenerator.from_config(CONFIG)
    with pytest.raises(SensorInputError, match="no inputs"):
        gen.evaluate_action(np.zeros((0, 3)))
    gen.begin_action()
    with pytest.raises(ActionStateError, match="at least one input"):
        gen.end_action()
