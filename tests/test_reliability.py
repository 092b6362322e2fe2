"""One regression test (or more) per defect of the reliability issue, numbered as there."""

from __future__ import annotations

import dataclasses
import errno
import itertools
import math
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import sgreward
import sgreward.envs
from sgreward import (
    ActionStateError,
    ConfigError,
    LogarithmicIntegration,
    MapError,
    PredictorSpec,
    RewardGenerator,
    SensorInputError,
    SensorSpec,
    WeightedAverageIntegration,
    make_generator,
)
from sgreward.cli import main
from sgreward.core import indicators
from sgreward.core.predictors import LinearARPredictor, training_pairs
from sgreward.core.svr_solver import solve_epsilon_svr
from sgreward.gym import SGRReward
from sgreward.replay import evaluate_log

CONFIG = sgreward.paper_config()
PAVED = np.column_stack([np.full(100, 2.0), np.full(100, 20.0), np.zeros(100)])


def _paved(rng: np.random.Generator) -> np.ndarray:
    block = PAVED.copy()
    block[:, 0] += 0.5 * rng.uniform(-1, 1, 100)
    return block


# ---------------------------------------------------------------------- 1. poisoned state
@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_1_huge_finite_readings_are_clipped_and_poison_nothing(engine):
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


def test_1_integers_beyond_float64_are_refused_not_overflowing():
    gen = RewardGenerator.from_config(CONFIG)
    with pytest.raises(SensorInputError, match="must be real numbers"):
        gen.evaluate_action([[10**400, 20, 0]])


def test_1_a_far_out_action_no_longer_marks_the_sensor_for_thousands_of_actions():
    gen = RewardGenerator.from_config(CONFIG)
    rng = np.random.default_rng(0)
    for _ in range(20):
        gen.evaluate_action(_paved(rng))
    spike = _paved(rng)
    spike[:, 0] = 1e6  # read as the sensor's maximum, 10
    assert gen.evaluate_action(spike).clipped[0] == 100
    active = sum(bool(gen.evaluate_action(_paved(rng)).active[0]) for _ in range(2000))
    assert active <= 2  # only the action right after it (the predictor saw the 10s); was 94


def test_1_out_of_range_error_mode_refuses_with_the_sensor_and_index():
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
def test_1_keep_mode_passes_a_reading_beyond_max_to_eq4_and_counts_it(engine):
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


def test_1_keep_mode_is_the_same_on_both_engines_and_saturates_far_out():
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


# ---------------------------------------------------------------------- 2. accepted configs
@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: PredictorSpec(c=1e308), r"c must be <= 1e\+06, got 1e\+308 \(the solver"),
        (lambda: WeightedAverageIntegration(x1=-1000.0), "x1 must be >= -100"),
        (lambda: WeightedAverageIntegration(x4=5e-324), r"\|x4\| >= 1e-06"),
        (lambda: LogarithmicIntegration(rho=1e308), r"rho must be <= 1e\+06"),
        (lambda: PredictorSpec(history=10**6), "history must be <= 2000"),
        (lambda: SensorSpec("v", -1e300, 1e300), r"min must be >= -1e\+12"),
    ],
)
def test_2_unbounded_fields_are_bounded_with_a_reason(build, message):
    with pytest.raises(ConfigError, match=message):
        build()


def test_2_every_svr_fit_is_capped():
    rng = np.random.default_rng(1)
    x, y = training_pairs(rng.uniform(0, 1, 100), 5)
    coef, _, iterations = solve_epsilon_svr(x, y, 1e6, 0.0, 1e3, 1e-3, 50)
    assert iterations == 50
    assert np.isfinite(coef).all()


def test_2_weighted_average_is_finite_across_its_bounds():
    ev = np.array([0.05, 0.223, 0.3, 0.49, 0.0, 1.0])
    for x in itertools.product([-100.0, 0.0, 100.0], [-1e3, 2.4, 1e3], [-1e3, 0.5], [1e-6, -1e6]):
        integ = WeightedAverageIntegration(*x)
        for mask in itertools.product([False, True], repeat=3):
            value = integ(ev[:3], np.array(mask)) if any(mask) else integ(ev[:3])
            assert np.isfinite(value)


def test_2_linear_predictor_without_ridge_on_a_constant_stream():
    predictor = LinearARPredictor(window=5, ridge=0.0)
    for _ in range(3):
        predictor.fit(np.full(100, 0.2))
        np.testing.assert_allclose(predictor.predict(np.full((4, 5), 0.2)), 0.2, atol=1e-12)
    linear = dataclasses.replace(
        CONFIG.sensors[1], predictor=PredictorSpec(kind="linear", ridge=0.0)
    )
    gen = RewardGenerator([CONFIG.sensors[0], linear, CONFIG.sensors[2]])
    for _ in range(5):  # raised LinAlgError on every action after the first before
        assert np.isfinite(gen.evaluate_action(PAVED).reward)


# ---------------------------------------------------------------------- 3. public functions
def test_3_magnitude_is_in_range_where_it_returned_nan():
    assert 0.0 <= float(indicators.magnitude(1.6e308, -1e308, 0.0, 2.0)) <= 1.0
    assert float(indicators.magnitude(math.inf, 8.988e307, 0.0, 2.0)) in (0.0, 1.0)
    values = [-1.7e308, -1e308, -1e154, -1.0, -1e-310, 0.0, 1e-310, 1.0, 1e154, 1e308, 1.7e308]
    grid = np.array(list(itertools.product([*values, math.inf, -math.inf], values, values)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for n in (1e-300, 0.08, 2.0, 1e300):
            out = indicators.magnitude(grid[:, 0], grid[:, 1], grid[:, 2], n)
            assert ((out >= 0) & (out <= 1)).all()


def test_3_limits_and_refusals_of_the_other_indicators():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert float(indicators.predictability(1e300, 20.0)) == 0.0
        assert float(indicators.predictability(math.inf, 20.0)) == 0.0
        assert float(indicators.no_input(math.inf, 250.0)) == 0.0
    with pytest.raises(ConfigError, match="s must be finite and > 0"):
        indicators.predictability(1e300, math.inf)
    with pytest.raises(ConfigError, match="k must be finite and > 0"):
        indicators.no_input(math.inf, math.inf)
    with pytest.raises(SensorInputError, match="NaN"):
        indicators.magnitude(math.nan, 5.0, 10.0, 0.08)


# ---------------------------------------------------------------------- 4. reference engine
def test_4_reference_engine_checks_like_the_fast_one():
    ref = make_generator(CONFIG, engine="reference")
    with pytest.raises(ActionStateError, match="begin_action"):
        ref.observe([1.0, 20.0, 0.0])
    ref.begin_action()
    with pytest.raises(SensorInputError, match="sensor 'temperature' is nan"):
        ref.observe([1.0, math.nan, 0.0])
    with pytest.raises(SensorInputError, match=r"shape \(2,\), expected \(3,\)"):
        ref.observe([1.0, 2.0])
    assert [s.count for s in ref.sensors] == [0, 0, 0]  # type: ignore[attr-defined]
    ref.observe([1.0, 20.0, 0.0])
    ref.end_action()
    with pytest.raises(ActionStateError, match="outside an action"):
        ref.end_action()


def test_4_reference_engine_survives_a_threshold_at_its_maximum():
    spec = SensorSpec("s", 0.0, 1.0, delta0=0.5, beta=1.0)  # delta jumps to mu = max
    for engine in ("fast", "reference"):
        gen = make_generator(sgreward.SGRConfig((spec,)), engine=engine)
        result = gen.evaluate_action(np.ones((10, 1)))
        assert 0.0 <= result.evaluations[0] <= 1.0


def test_4_reference_engine_refuses_predictors_it_does_not_implement():
    linear = dataclasses.replace(CONFIG.sensors[0], predictor=PredictorSpec(kind="linear"))
    with pytest.raises(ConfigError, match="only the paper's SVR"):
        make_generator(CONFIG.replace(sensors=(linear, *CONFIG.sensors[1:])), engine="reference")


def test_4_evaluate_on_the_reference_engine_with_a_huge_cell(tmp_path, config_toml):
    log = tmp_path / "log.csv"
    log.write_text("vibration,temperature,collision\n1e308,20,0\n2,20,0\n")
    status = main(
        ["evaluate", str(log), "--config", str(config_toml), "--inputs-per-action", "2",
         "--engine", "reference", "--out", str(tmp_path / "out"), "--no-plot"]
    )  # fmt: skip
    assert status == 0


# ---------------------------------------------------------------------- 5. CSV bytes
def _log_with_bad_byte(path: Path, bad_line: int, rows: int = 2000) -> None:
    lines = [b"vibration,temperature,collision"]
    lines += [f"{2 + 0.1 * (i % 5)},20,0".encode() for i in range(rows)]
    lines[bad_line - 1] = lines[bad_line - 1].replace(b".", b".\xff", 1)
    path.write_bytes(b"\n".join(lines) + b"\n")


@pytest.mark.parametrize("bad_line", [3, 60, 1001])
def test_5_a_bad_byte_is_reported_on_its_own_line(tmp_path, bad_line):
    log = tmp_path / "log.csv"
    _log_with_bad_byte(log, bad_line)
    gen = RewardGenerator.from_config(CONFIG)
    with pytest.raises(SensorInputError, match=rf"log.csv:{bad_line}: column 'vibration': byte"):
        list(evaluate_log(log, gen, inputs_per_action=100))
    replay = evaluate_log(log, RewardGenerator.from_config(CONFIG), 100, skip_bad=True)
    records = list(replay)
    assert replay.skipped == 1
    assert sum(r.n_inputs for r in records) == 1999  # only that row was skipped


# ---------------------------------------------------------------------- 6. signals
# (subprocess tests in tests/test_signals.py)


# ---------------------------------------------------------------------- 7. exit 2, no traceback
@pytest.fixture
def config_toml(tmp_path: Path) -> Path:
    path = tmp_path / "robot.toml"
    path.write_text(sgreward.dump_config(CONFIG))
    return path


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"gamma_e = 0.02\n# caf\xe9\n", "line 2, column 6: byte 0xe9 is not UTF-8"),
        (
            b'[integration]\nmethod = ["logarithmic"]\n[[sensor]]\nname = "a"\nmin = 0.0\n'
            b"max = 1.0\n",
            "method must be one of",
        ),
        (b"x = " + b"[" * 100_000, "nested too deeply"),  # past mypy's limit of 2**14 too
    ],
)
def test_7_bad_config_files_exit_2_with_a_message(tmp_path, capsys, content, message):
    bad = tmp_path / "bad.toml"
    bad.write_bytes(content)
    out = tmp_path / "never"
    status = main(["reproduce", "--trials", "1", "--config", str(bad), "--out", str(out)])
    assert status == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_7_a_utf8_byte_order_mark_is_accepted_in_configs_and_maps(tmp_path):
    config = tmp_path / "bom.toml"
    config.write_bytes(b"\xef\xbb\xbf" + sgreward.dump_config(CONFIG).encode())
    assert sgreward.load_config(config) == CONFIG
    grid = tmp_path / "bom.txt"
    grid.write_bytes(b"\xef\xbb\xbfS . G\n")
    assert sgreward.envs.load_map(grid).shape == (1, 3)
    latin = tmp_path / "latin.txt"
    latin.write_bytes(b"S . G \xe9\n")
    with pytest.raises(MapError, match=r"latin\.txt: line 1, column 7: byte 0xe9"):
        sgreward.envs.load_map(latin)


def test_7_disk_full_exits_2_and_leaves_no_temporary_file(tmp_path, capsys, monkeypatch):
    from sgreward import _io

    original = _io.TempFiles.new
    calls = []

    def full(self, name):  # the third file finds the disk full
        calls.append(name)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.out / name))
        return original(self, name)

    monkeypatch.setattr(_io.TempFiles, "new", full)
    out = tmp_path / "out"
    status = main(
        ["reproduce", "--trials", "2", "--seeds", "1", "--methods", "Manual1", "--jobs", "1",
         "--out", str(out), "--no-progress"]
    )  # fmt: skip
    assert status == 2
    assert "No space left on device" in capsys.readouterr().err
    assert not out.exists() or list(out.iterdir()) == []


def test_7_an_early_error_leaves_no_output_folder(tmp_path, config_toml, capsys):
    log = tmp_path / "log.csv"
    log.write_text("vibration,temperature\n1,2\n")  # no collision column
    out = tmp_path / "deep" / "out"
    status = main(
        ["evaluate", str(log), "--config", str(config_toml), "--inputs-per-action", "1",
         "--out", str(out)]
    )  # fmt: skip
    assert status == 2
    assert "column 'collision': missing" in capsys.readouterr().err
    assert not (tmp_path / "deep").exists()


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
def test_8_no_silent_coercion(engine, block, message):
    gen = make_generator(CONFIG, engine=engine)
    with pytest.raises(SensorInputError, match=message):
        gen.evaluate_action(block)


def test_8_csv_numbers_are_plain_ascii(tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("vibration,temperature,collision\n1_0,20,0\n١٢,20,0\n2,20,0\n", "utf-8")
    replay = evaluate_log(log, RewardGenerator.from_config(CONFIG), 10, skip_bad=True)
    records = list(replay)
    assert replay.skipped == 2
    assert records[0].n_inputs == 1


def test_8_one_rule_for_empty_actions():
    gen = RewardGenerator.from_config(CONFIG)
    with pytest.raises(SensorInputError, match="no inputs"):
        gen.evaluate_action(np.zeros((0, 3)))
    gen.begin_action()
    with pytest.raises(ActionStateError, match="at least one input"):
        gen.end_action()


# ---------------------------------------------------------------------- 9. wrappers
def test_9_a_failing_sensor_function_is_named_with_env_episode_and_step():
    def broken(obs, info):
        raise KeyError("lidar")

    env = SGRReward(gym.make("sgreward/PathGrid-v0"), RewardGenerator.from_config(CONFIG), broken)
    env.reset(seed=0)
    with pytest.raises(SensorInputError, match=r"step 1 of episode 1: sensors\(obs, info\) raised"):
        env.step(1)


def test_9_vector_wrapper_refuses_a_missing_block_like_the_single_wrapper():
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
