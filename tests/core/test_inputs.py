"""Inputs as the contract says (issue 24, items 5, 7 and 10's indicators), fuzzed.

Any real-valued array layout (read-only, broadcast, strided, Fortran-ordered, byte-swapped,
other real dtypes) gives the result of a contiguous float64 copy, bit for bit, in every
path through ``ReadingRules``; booleans, text, bytes, None, complex numbers and objects are
refused in every position, naming the sensor, with the generator unchanged. Hypothesis
runs the repository's fixed ``ci`` profile (tests/conftest.py).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sgreward
import sgreward.envs
from _support import assert_state_equal, random_blocks
from sgreward import (
    ConfigError,
    LogarithmicIntegration,
    RewardGenerator,
    SensorInputError,
    SensorSpec,
    WeightedAverageIntegration,
    make_generator,
)
from sgreward.core.indicators import combine, magnitude, no_input, predictability
from sgreward.gym import SGRReward

CONFIG = sgreward.paper_config()
NAMES = CONFIG.sensor_names


def warm() -> RewardGenerator:
    gen = RewardGenerator.from_config(CONFIG)
    for block in random_blocks(np.random.default_rng(5), 3):
        gen.evaluate_action(block)
    return gen


WARM = warm()


def snapshot(gen: RewardGenerator) -> dict[str, Any]:
    return {k: v.copy() for k, v in gen.state._asdict().items() if k != "scratch"}


def layouts(block: np.ndarray, how: int) -> np.ndarray:
    """``block`` (float64, C order) in another layout with the same values."""
    if how == 0:  # read-only, from a buffer
        return np.frombuffer(block.tobytes()).reshape(block.shape)
    if how == 1:  # read-only, every row the same memory
        return np.broadcast_to(block[:1], (1, block.shape[1])) if len(block) else block
    if how == 2:  # strided: every other row and column of a larger array
        big = np.zeros((2 * block.shape[0], 2 * block.shape[1]))
        big[::2, ::2] = block
        return big[::2, ::2]
    if how == 3:
        return np.asfortranarray(block)
    if how == 4:  # byte-swapped
        return block.astype(">f8")
    if how == 5:  # read-only and byte-swapped and Fortran-ordered
        out = np.asfortranarray(block.astype(">f8"))
        out.flags.writeable = False
        return out
    return block.astype(">f4").astype(np.float64)[::-1][::-1]  # negative strides


def same_result(block: np.ndarray, variant: np.ndarray) -> None:
    a, b = WARM.copy(), WARM.copy()
    expected = np.array(variant, dtype=np.float64, order="C")  # the contiguous copy
    ra = a.evaluate_action(expected, trace=True)
    rb = b.evaluate_action(variant, trace=True)
    assert ra.reward == rb.reward
    np.testing.assert_array_equal(ra.evaluations, rb.evaluations)
    for field in ("mu", "threshold", "e", "m_e"):
        np.testing.assert_array_equal(getattr(ra.trace, field), getattr(rb.trace, field))
    assert_state_equal(snapshot(a), snapshot(b))
    checked = b.check_block(variant)
    assert checked.flags.writeable
    assert checked.flags.c_contiguous
    assert checked.dtype == np.float64
    assert checked.dtype.isnative
    assert checked.tobytes() == a.check_block(expected).tobytes()
    for row in range(min(len(variant), 3)):  # the streaming path, one reading at a time
        a.begin_action()
        b.begin_action()
        a.observe(expected[row])
        b.observe(variant[row])
        assert a.end_action().reward == b.end_action().reward


@pytest.mark.parametrize("how", range(7))
@pytest.mark.parametrize("n_inputs", [1, 2, 37])
def test_every_layout_gives_the_contiguous_copys_result(how, n_inputs):
    block = random_blocks(np.random.default_rng(how), 1, n_inputs)[0]
    block[0, 0] = 25.0  # clipped
    same_result(block, layouts(block, how))


@settings(max_examples=60)
@given(
    st.integers(0, 6),
    st.integers(1, 40),
    st.sampled_from(["<f8", ">f8", "<f4", ">i4", "<u2", ">i8", "<f2"]),
    st.integers(0, 2**32 - 1),
)
def test_layouts_and_dtypes_fuzzed(how, n_inputs, dtype, seed):
    block = random_blocks(np.random.default_rng(seed), 1, n_inputs)[0] * 3 - 2
    typed = block.astype(dtype)
    same_result(typed.astype(np.float64), layouts(typed.astype(np.float64), how))
    same_result(typed.astype(np.float64), typed)


def test_read_only_rows_run_where_they_failed_after_resetting_the_state():
    # Before: numba's TypingError on a read-only row, raised after begin_action had reset
    # M_E to 0.5 and the input counts to 0.
    block = np.frombuffer(np.array([2.0, 20.0, 0.0]).tobytes()).reshape(1, 3)
    gen, twin = WARM.copy(), WARM.copy()
    assert gen.evaluate_action(block).reward == twin.evaluate_action(block.copy()).reward
    for g, reading in ((gen, block[0]), (twin, block[0].copy())):
        g.begin_action()
        g.observe(reading)
        assert g.end_action().n_inputs == 1
    assert_state_equal(snapshot(gen), snapshot(twin))


BAD_ITEMS = [
    (True, "booleans"),
    (np.True_, "booleans"),
    (np.array(False), "booleans"),
    ("1.0", "text"),
    (b"1", "bytes"),
    (None, "None"),
    (1j, "complex"),
    (np.complex64(1), "complex"),
    (object(), "objects"),
    (10**400, "too large"),
]


@settings(max_examples=80)
@given(
    st.sampled_from(range(len(BAD_ITEMS))),
    st.integers(1, 6),
    st.data(),
    st.sampled_from(["list", "tuple", "rows", "mapping"]),
)
def test_non_real_items_are_refused_in_every_position(which, n_inputs, data, form):
    item, hint = BAD_ITEMS[which]
    row = data.draw(st.integers(0, n_inputs - 1))
    col = data.draw(st.integers(0, len(NAMES) - 1))
    values: list[list[Any]] = random_blocks(np.random.default_rng(row), 1, n_inputs)[0].tolist()
    values[row][col] = item
    block: Any = values
    if form == "tuple":
        block = tuple(tuple(r) for r in values)
    elif form == "rows":  # a list of array rows; the bad row holds the item
        block = [
            np.array(r, dtype=object) if i == row else np.array(r) for i, r in enumerate(values)
        ]
    elif form == "mapping":
        block = {n: [r[j] for r in values] for j, n in enumerate(NAMES)}
    gen = WARM.copy()
    before = snapshot(gen)
    with pytest.raises(SensorInputError, match=hint) as info:
        gen.evaluate_action(block)
    assert info.value.sensor == NAMES[col]
    if form != "mapping":
        assert info.value.index == row
        assert f"sensor {NAMES[col]!r} input {row}" in str(info.value)
    with pytest.raises(SensorInputError, match=hint):
        gen.check_block(block)
    gen.begin_action()
    reading: Any = (
        values[row] if form != "mapping" else {n: values[row][j] for j, n in enumerate(NAMES)}
    )
    with pytest.raises(SensorInputError, match=hint) as info:
        gen.observe(reading)
    assert info.value.sensor == NAMES[col]
    gen.observe([2.0, 20.0, 0.0])
    gen.end_action()
    assert before.keys() == snapshot(gen).keys()


def test_zero_d_bool_arrays_and_numpy_bools_in_rows_were_coerced():
    gen = WARM.copy()
    before = snapshot(gen)
    for block in (
        [[2.0, np.array(True), 0.0]],
        [[2.0, 20.0, np.True_]],
        [np.array([True, True, False])],
    ):
        with pytest.raises(SensorInputError, match="booleans"):
            gen.evaluate_action(block)
    gen.begin_action()
    with pytest.raises(SensorInputError, match=r"sensor 'collision'.*booleans"):
        gen.observe([2.0, 20.0, np.array(False)])
    with pytest.raises(SensorInputError, match=r"sensor 'vibration'.*booleans"):
        gen.observe({"vibration": np.array(True), "temperature": 20.0, "collision": 0.0})
    gen.observe([2.0, 20.0, 0.0])
    assert gen.end_action().n_inputs == 1
    assert_state_equal(before["hist_len"], snapshot(gen)["hist_len"])


def test_gym_wrapper_takes_read_only_blocks():
    def sensors(obs: Any, info: dict[str, Any]) -> np.ndarray:
        block = np.asarray(info["sensors"], dtype=np.float64)
        return np.frombuffer(block.tobytes()).reshape(block.shape)  # read-only

    results = []
    for fn in (None, sensors):  # one input per action: a read-only (1, 3) block
        base = gym.make("sgreward/PathGrid-v0", inputs_per_action=1)
        env = SGRReward(base, RewardGenerator.from_config(CONFIG), fn)
        env.reset(seed=3)
        results.append([float(env.step(a)[1]) for a in [0, 1, 2, 3, 1, 1]])
    assert results[0] == results[1]


@pytest.mark.parametrize(
    "call",
    [
        lambda: LogarithmicIntegration()(["0.2", "0.3"]),
        lambda: LogarithmicIntegration()("0.3"),
        lambda: LogarithmicIntegration()([True, False]),
        lambda: WeightedAverageIntegration()(np.array([True, False])),
        lambda: WeightedAverageIntegration()([0.2, None]),
        lambda: LogarithmicIntegration()([0.2, b"0.3"]),
    ],
)
def test_integrations_refuse_text_and_booleans(call):
    with pytest.raises(SensorInputError, match="evaluations must be"):
        call()


@pytest.mark.parametrize(
    ("call", "argument"),
    [
        (lambda: magnitude([1.0, 2.0, 3.0], [1.0, 2.0], 10.0, 0.1), "delta"),
        (lambda: magnitude(1.0, 0.0, np.zeros(2), np.ones(3)), "n"),
        (lambda: predictability(np.zeros((2, 3)), np.ones(2)), "s"),
        (lambda: no_input(np.zeros(4), np.ones(5)), "k"),
        (lambda: combine([0.1, 0.2], [0.1, 0.2, 0.3], 0.4), "e_p"),
    ],
)
def test_indicators_name_the_argument_that_does_not_broadcast(call, argument):
    with pytest.raises(SensorInputError, match=rf": {argument} has shape"):
        call()


def test_longdouble_beyond_float64_saturates_without_a_warning():
    big = np.longdouble(10) ** 400
    if not np.isfinite(big):  # pragma: no cover - a platform whose longdouble is float64
        pytest.skip("longdouble is float64 here")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert float(magnitude(big, 0.0, 10.0, 0.1)) == 0.0  # mu = inf: the limit
        assert float(predictability(big, 2.0)) == 0.0
        assert float(no_input(big, 5.0)) == 0.0
        with pytest.raises(SensorInputError, match="delta must be finite"):
            magnitude(1.0, big, 10.0, 0.1)
        with pytest.raises(ConfigError, match="s must be finite"):
            predictability(1.0, big)
        with pytest.raises(SensorInputError, match="finite"):
            WARM.copy().evaluate_action(np.array([[2.0, big, 0.0]], dtype=np.longdouble))
        assert math.isfinite(WARM.copy().evaluate_action(np.full((2, 3), np.longdouble(1))).reward)


PAVED = np.column_stack([np.full(100, 2.0), np.full(100, 20.0), np.zeros(100)])


# ---------------------------------------------------------------------- 1. poisoned state
@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_huge_finite_readings_are_clipped_and_poison_nothing(engine):
    gen = make_generator(CONFIG, engine=engine)
    block = PAVED.copy()
    block[3:5, 0] = 1e308  # two of them overflowed Eq. 2's sum before
    block[6, 1] = 1.3e154  # the reference's (x - f)**2 overflowed
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = gen.evaluate_action(block)
        later = gen.evaluate_action(PAVED)
    assert result.clipped.tolist() == [2, 1, 0]
    assert np.isfinite(result.evaluations).all()
    assert math.isfinite(result.reward)
    assert np.isfinite(later.evaluations).all()
    assert all(math.isfinite(s.delta) for s in gen.sensors)  # type: ignore[attr-defined]


def test_integers_beyond_float64_are_refused_not_overflowing():
    gen = RewardGenerator.from_config(CONFIG)
    with pytest.raises(SensorInputError, match="must be real numbers"):
        gen.evaluate_action([[10**400, 20, 0]])


def _paved(rng: np.random.Generator) -> np.ndarray:
    block = PAVED.copy()
    block[:, 0] += 0.5 * rng.uniform(-1, 1, 100)
    return block


def test_a_far_out_action_no_longer_marks_the_sensor_for_thousands_of_actions():
    gen = RewardGenerator.from_config(CONFIG)
    rng = np.random.default_rng(0)
    for _ in range(20):
        gen.evaluate_action(_paved(rng))
    spike = _paved(rng)
    spike[:, 0] = 1e6  # read as the sensor's maximum, 10
    assert gen.evaluate_action(spike).clipped[0] == 100
    active = sum(bool(gen.evaluate_action(_paved(rng)).active[0]) for _ in range(2000))
    assert active <= 2  # only the action right after it (the predictor saw the 10s); was 94


def test_out_of_range_error_mode_refuses_with_the_sensor_and_index():
    strict = dataclasses.replace(CONFIG.sensors[0], out_of_range="error")
    gen = RewardGenerator([strict, *CONFIG.sensors[1:]])
    block = PAVED.copy()
    block[7, 0] = 11.0
    before = gen.learned_state()
    with pytest.raises(SensorInputError, match=r"sensor 'vibration' input 7 is 11.0, outside"):
        gen.evaluate_action(block)
    assert gen.learned_state().keys() == before.keys()
    with pytest.raises(ConfigError, match="out_of_range must be one of clip, error, keep"):
        SensorSpec("v", 0.0, 1.0, out_of_range="wrap")  # type: ignore[arg-type]


def _kept(engine: str) -> sgreward.SGRGenerator:
    keep = dataclasses.replace(CONFIG.sensors[0], out_of_range="keep")
    return make_generator(CONFIG.replace(sensors=(keep, *CONFIG.sensors[1:])), engine=engine)


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_keep_mode_passes_a_reading_beyond_max_to_eq4_and_counts_it(engine):
    clip, keep = make_generator(CONFIG, engine=engine), _kept(engine)
    rng = np.random.default_rng(3)
    for _ in range(5):
        block = _paved(rng)
        clip.evaluate_action(block)
        keep.evaluate_action(block)
    spike = _paved(rng)
    spike[60, 0] = 14.0  # vibration's max is 10
    clipped, kept = clip.evaluate_action(spike), keep.evaluate_action(spike)
    assert clipped.clipped[0] == kept.clipped[0] == 1
    # the prediction error is 12 rather than 8: a lower Eq. 4 indicator, a lower M_E
    assert kept.evaluations[0] < clipped.evaluations[0]
    assert kept.evaluations[1:].tolist() == clipped.evaluations[1:].tolist()
    far = _paved(rng)
    far[:, 0] = 30.0  # a whole action far above max: Eq. 3's threshold stops at max
    for _ in range(3):
        result = keep.evaluate_action(far)
        assert result.active[0]
        assert result.evaluations[0] < 0.5
    assert keep.sensors[0].delta <= CONFIG.sensors[0].max  # type: ignore[attr-defined]


def test_keep_mode_is_the_same_on_both_engines_and_saturates_far_out():
    fast, ref, far = _kept("fast"), _kept("reference"), _kept("fast")
    rng = np.random.default_rng(4)
    span = CONFIG.sensors[0].span
    for i in range(6):
        block = _paved(rng)
        if i >= 3:
            block[50 + i, 0] = 1e300 if i == 5 else 10.0 + 3.0 * i
        a, b = fast.evaluate_action(block), ref.evaluate_action(block)
        assert a.reward == pytest.approx(b.reward, abs=1e-9)
        np.testing.assert_allclose(a.evaluations, b.evaluations, atol=1e-9, rtol=0)
        if i == 5:  # 1e300 reads as max + KEEP_SPANS spans
            block[55, 0] = CONFIG.sensors[0].max + sgreward.core.sensor.KEEP_SPANS * span
        c = far.evaluate_action(block)
        assert c.reward == a.reward
        assert math.isfinite(a.reward)


# ---------------------------------------------------------------------- 8. silent coercion
@pytest.mark.parametrize(
    ("block", "message"),
    [
        (PAVED.astype(np.complex128), "complex numbers"),
        (PAVED.astype("datetime64[s]"), "dates"),
        (np.ma.array(PAVED, mask=np.zeros_like(PAVED, dtype=bool)), "masked array"),
        (PAVED > 1, "booleans"),
        ([[True, 20.0, 0.0]], "booleans"),
        (PAVED.astype(str), "text"),
        (PAVED.astype(bytes), "bytes"),
        ("1.0", "must be numbers, got str"),
    ],
)
@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_no_silent_coercion(engine, block, message):
    gen = make_generator(CONFIG, engine=engine)
    with pytest.raises(SensorInputError, match=message):
        gen.evaluate_action(block)
