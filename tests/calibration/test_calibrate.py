"""Calibration from normal operation: false alarms at the requested rate, anomalies caught."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import sgreward
from _support import linear_base
from sgreward import ConfigError, SensorInputError, SensorSpec
from sgreward.calibration import fit_calibration
from sgreward.calibration._tail import min_samples, upper_quantile
from sgreward.cli import main
from sgreward.envs import default_map, sensor_block
from sgreward.experiment import ExperimentSettings, run_one
from sgreward.experiment._paper import PAPER_REWARDS
from sgreward.experiment.settings import Interpretation
from sgreward.testing.synthetic import ANOMALIES, SYNTHETIC_SENSORS, SyntheticRobot, inject

gym.register_envs(sgreward)


@pytest.fixture(scope="module")
def calibrated() -> tuple[sgreward.calibration.Calibration, SyntheticRobot]:
    robot = SyntheticRobot(np.random.default_rng(0))
    cal = fit_calibration(
        robot.actions(4000), robot.sensors(), false_alarm=1e-2, base=linear_base()
    )
    return cal, robot


def test_tail_quantile_is_empirical_where_data_suffice_and_extrapolates_beyond():
    rng = np.random.default_rng(1)
    x = rng.exponential(1.0, 20_000)
    assert upper_quantile(x, 0.01) == pytest.approx(-math.log(0.01), rel=0.05)
    # 2e-5 is beyond the data's reach (0.4 expected exceedances): the tail model extrapolates
    assert upper_quantile(x, 2e-5) == pytest.approx(-math.log(2e-5), rel=0.15)
    assert upper_quantile(x, 2e-5) >= x.max()
    with pytest.raises(ConfigError, match="too little normal data"):
        upper_quantile(x[:100], 1e-5)
    assert min_samples(1e-3) == 50


def test_held_out_false_alarms_at_most_twice_the_rate(calibrated):
    cal, robot = calibrated
    gen = sgreward.RewardGenerator.from_config(cal.config)
    held_out = robot.actions(6000)
    alarms = sum(bool(gen.evaluate_action(block).active.any()) for block in held_out)
    assert alarms / len(held_out) <= 2 * cal.false_alarm
    assert cal.measured <= 2 * cal.false_alarm  # in sample too


def test_the_calibration_tells_busy_from_silent_sensors(calibrated):
    cal, _ = calibrated
    kinds = {s.name: s.kind for s in cal.sensors}
    assert kinds == {
        "vibration": "busy",
        "temperature": "busy",
        "current": "busy",
        "bump": "silent",
    }
    bump = cal.config.sensors[3]
    assert bump.k == 1e15  # Eq. 7 off: a switch that is normally open must not drift to danger
    assert bump.min == 0.0  # the given range; max raised, as a normal contact at an
    assert bump.max > 1.0  # action's start would trip Eq. 1 at (0 + 1) / 2


@pytest.mark.parametrize("kind", list(ANOMALIES))
def test_injected_anomalies_are_caught_by_the_sensor_concerned(calibrated, kind):
    cal, robot = calibrated
    gen = sgreward.RewardGenerator.from_config(cal.config)
    warm = robot.actions(200)
    for block in warm:
        gen.evaluate_action(block)
    data = np.concatenate(warm)
    spread = data.max(axis=0) - data.min(axis=0)
    rng = np.random.default_rng(7)
    for column, name in enumerate(SYNTHETIC_SENSORS[:3]):  # the busy sensors
        caught = 0
        for _ in range(100):
            block = inject(robot.action(), kind, column, float(spread[column]), rng)
            caught += bool(gen.copy().evaluate_action(block).active[column])
        assert caught >= 99, (kind, name, caught)


def test_calibrated_sensors_keep_readings_above_max_so_a_spike_keeps_its_size():
    """max is Eq. 1's crossing here, not a bound: a spike above it must reach Eq. 4 whole."""
    robot = SyntheticRobot(np.random.default_rng(8))
    cal = fit_calibration(
        robot.actions(4000), robot.sensors(), false_alarm=1e-3, base=linear_base()
    )
    assert [s.out_of_range for s in cal.config.sensors] == ["keep"] * 4
    gen = sgreward.RewardGenerator.from_config(cal.config)
    for block in robot.actions(200):
        gen.evaluate_action(block)
    rng = np.random.default_rng(9)
    caught = beyond = 0
    for _ in range(100):
        result = gen.copy().evaluate_action(inject(robot.action(), "spike", 0, 1.0, rng))
        caught += bool(result.active[0])
        beyond += bool(result.clipped[0])
    assert beyond == 100  # every spike lies above the calibrated max
    assert caught >= 99


def test_every_calibrated_constant_is_a_valid_config(calibrated, tmp_path):
    cal, _ = calibrated
    path = tmp_path / "sensors.toml"
    path.write_text(sgreward.dump_config(cal.config))
    assert sgreward.load_config(path) == cal.config


def test_clear_errors():
    robot = SyntheticRobot(np.random.default_rng(3))
    normal = robot.actions(300)
    constant = [np.column_stack([b[:, 0], np.full(100, 7.0)]) for b in normal]
    with pytest.raises(ConfigError, match=r"sensor 'flat' is constant \(7\.0\).*give its range"):
        fit_calibration(constant, ["vib", "flat"], false_alarm=1e-2, base=linear_base())
    with pytest.raises(ConfigError, match="too little normal data"):
        fit_calibration(
            normal[:40], robot.sensors(), false_alarm=1e-3, base=linear_base(), small_log="refuse"
        )
    with pytest.raises(ConfigError, match=r"too little normal data.*at least 20 for a conserv"):
        fit_calibration(normal[:19], robot.sensors(), false_alarm=1e-3, base=linear_base())
    with pytest.raises(ConfigError, match="small_log must be one of bound, refuse"):
        fit_calibration(normal, robot.sensors(), base=linear_base(), small_log="guess")
    broken = [b.copy() for b in normal]
    broken[5][3, 1] = np.nan
    with pytest.raises(SensorInputError, match="normal action 5, input 3, column 1 is not finite"):
        fit_calibration(broken, robot.sensors(), false_alarm=1e-2, base=linear_base())
    with pytest.raises(ConfigError, match=r"false_alarm must be <= 0\.5"):
        fit_calibration(normal, robot.sensors(), false_alarm=0.7)
    with pytest.raises(ConfigError, match="inputs_per_action"):
        fit_calibration(np.concatenate(normal), robot.sensors(), false_alarm=1e-2)


def test_cli_calibrate_writes_a_config_that_evaluate_reads(tmp_path, capsys):
    robot = SyntheticRobot(np.random.default_rng(4))
    data = np.concatenate(robot.actions(600))
    log = tmp_path / "normal.csv"
    lines = ["t," + ",".join(SYNTHETIC_SENSORS)]
    lines += [f"{i}," + ",".join(f"{v:.6f}" for v in row) for i, row in enumerate(data)]
    lines.insert(50, "49.5,oops,2,3,4")  # a bad row, skipped
    log.write_text("\n".join(lines) + "\n")
    base = tmp_path / "base.toml"
    base.write_text(sgreward.dump_config(linear_base()))
    out = tmp_path / "cal" / "sensors.toml"
    status = main(
        ["calibrate", str(log), "--out", str(out), "--inputs-per-action", "100",
         "--time-column", "t", "--range", "bump=0:1", "--false-alarm", "1e-2",
         "--config", str(base), "--skip-bad"]
    )  # fmt: skip
    assert status == 0, capsys.readouterr().err
    for name in ("sensors.toml", "calibration.png", "calibration.md", "calibration.json"):
        assert (out.parent / name).stat().st_size > 0, name
    assert sgreward.load_config(out).sensor_names == SYNTHETIC_SENSORS
    assert "skipped 1 bad rows" in capsys.readouterr().err
    status = main(
        ["evaluate", str(log), "--config", str(out), "--inputs-per-action", "100", "--skip-bad",
         "--out", str(tmp_path / "eval"), "--no-plot"]
    )  # fmt: skip
    assert status == 0


def _paved_log(n_actions: int, rng: np.random.Generator) -> list[np.ndarray]:
    """The robot driving paved, normal squares only (the env's own sensor model)."""
    grid = default_map()
    square = grid.start
    return [sensor_block(grid, square, square, False, rng) for _ in range(n_actions)]


def test_calibrated_on_paved_driving_propsgr_ranks_the_branches_as_table_5():
    """Calibrate on the paper's grid from normal driving only, then reproduce one seed."""
    ranges = [SensorSpec("temperature", 0.0, 100.0), SensorSpec("collision", 0.0, 1.0)]
    cal = fit_calibration(
        _paved_log(800, np.random.default_rng(5)), ["vibration", *ranges], false_alarm=1e-2
    )
    first = Interpretation(probe="final_state", map="paper", truncation="bootstrap")
    settings = ExperimentSettings(
        trials=300, probes=5, methods=("PropSGR",), seeds=(0,), readings=first
    )
    run = run_one("PropSGR", 0, settings, cal.config, default_map())
    probes = run.branch_probes(first)
    ours = {label: float(np.median(p.rewards)) for label, p in probes.items()}
    paper = PAPER_REWARDS["PropSGR"]
    assert (ours["((5,b),down)"] > ours["((3,b),up)"]) == (
        paper["((5,b),down)"] > paper["((3,b),up)"]
    )
    assert (ours["((3,f),up)"] > ours["((5,f),down)"]) == (
        paper["((3,f),up)"] > paper["((5,f),down)"]
    )


def test_the_linear_predictor_replaces_an_svr_whose_normal_errors_are_wider():
    """The RBF SVR extrapolates badly along a drift: calibrate keeps the better predictor."""
    robot = SyntheticRobot(np.random.default_rng(10))
    blocks = robot.actions(1500)
    chosen = fit_calibration(blocks, robot.sensors(), false_alarm=1e-2)  # the paper's SVR
    kept = fit_calibration(blocks, robot.sensors(), false_alarm=1e-2, choose_predictor=False)
    by_name = {c.name: c for c in chosen.sensors}
    current = chosen.config.sensors[2]
    assert current.name == "current"
    assert current.predictor.kind == "linear"
    assert kept.config.sensors[2].predictor.kind == "svr"
    replaced = by_name["current"].replaced
    assert replaced is not None
    assert by_name["current"].error < replaced  # a narrower tail than the SVR's
    assert replaced == pytest.approx(kept.sensors[2].error)
    for c, spec in zip(chosen.sensors, chosen.config.sensors, strict=True):
        assert (c.replaced is None) == (spec.predictor.kind == "svr")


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
