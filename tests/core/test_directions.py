"""Eq. 1 in both directions (beyond the paper): a drop of the level caught as a rise is."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import sgreward
from _support import linear_base
from sgreward import ConfigError, SensorSpec
from sgreward.calibration import fit_calibration
from sgreward.cli import main
from sgreward.core.indicators import magnitude
from sgreward.testing.synthetic import SYNTHETIC_SENSORS, SyntheticRobot, inject

NAMES = SYNTHETIC_SENSORS
SENSORS = SyntheticRobot.sensors()


def synthetic(seed: int) -> SyntheticRobot:
    return SyntheticRobot(np.random.default_rng(seed))


def drop(block: np.ndarray, column: int, spread: float) -> np.ndarray:
    """The mirror of the calibration tests' "level" anomaly: every input lowered by 2 spreads."""
    return inject(block, "drop", column, spread, np.random.default_rng(0))


@pytest.fixture(scope="module")
def calibrations() -> dict[str, sgreward.calibration.Calibration]:
    normal = synthetic(0).actions(4000)
    return {
        d: fit_calibration(normal, SENSORS, false_alarm=1e-2, base=linear_base(), directions=d)
        for d in ("above", "below", "auto")
    }


def test_the_mirrored_sigmoid():
    spec = SensorSpec("x", 0.0, 10.0, n=0.1, delta0=4.0, direction="below")
    gen = sgreward.RewardGenerator([spec])
    trace = gen.evaluate_action(np.array([[1.0], [1.0]]), trace=True).trace
    assert trace is not None
    # E_M below at mu is E_M above at 2 delta - mu (the threshold before Eq. 3 moves it)
    expected = magnitude(2 * 4.0 - 1.0, 4.0, 10.0, 0.1)
    assert trace.e_m[0, 0] == pytest.approx(float(expected), rel=1e-12)
    for x in (0.5, 3.0, 4.0, 6.5, 9.5):
        block = np.full((5, 1), x)
        e = {}
        for d in ("above", "below", "both"):
            fresh = sgreward.RewardGenerator([dataclasses.replace(spec, direction=d)])
            trace = fresh.evaluate_action(block, trace=True).trace
            assert trace is not None
            e[d] = trace.e_m[:, 0]
        np.testing.assert_array_equal(e["both"], np.minimum(e["above"], e["below"]))
        assert (e["below"] < 0.5).any() == (x < 1.0)  # (3 delta - max) / 2 = 1
    with pytest.raises(ConfigError, match="direction must be one of above, below, both"):
        SensorSpec("x", 0.0, 1.0, direction="up")  # type: ignore[arg-type]


def test_auto_looks_down_where_readings_have_room_below(calibrations):
    auto = calibrations["auto"]
    assert {c.name: c.direction for c in auto.sensors} == {
        "vibration": "both",
        "temperature": "both",
        "current": "both",
        "bump": "above",  # a switch at the floor of its range (silent)
    }
    assert [s.direction for s in auto.config.sensors] == ["both", "both", "both", "above"]
    assert "floor of its range" in auto.sensors[3].direction_reason
    assert all(c.direction == "above" for c in calibrations["above"].sensors)


@pytest.mark.parametrize("direction", ["below", "auto"])
def test_a_drop_is_caught_by_eq_1_only_when_it_looks_down(calibrations, direction):
    robot = synthetic(1)
    warm = robot.actions(200)
    data = np.concatenate(warm)
    spread = data.max(axis=0) - data.min(axis=0)
    gens = {}
    for d in ("above", direction):
        gen = sgreward.RewardGenerator.from_config(calibrations[d].config)
        for block in warm:
            gen.evaluate_action(block)
        gens[d] = gen
    for column, name in enumerate(NAMES[:3]):
        caught = {d: 0 for d in gens}
        for _ in range(100):
            block = drop(robot.action(), column, float(spread[column]))
            for d, gen in gens.items():
                trace = gen.copy().evaluate_action(block, trace=True).trace
                assert trace is not None
                caught[d] += bool((trace.e_m[:, column] < 0.5).any())
        assert caught[direction] >= 99, (name, caught)
        assert caught["above"] == 0, (name, caught)


def test_false_alarms_stay_within_the_rate(calibrations):
    held = synthetic(2).actions(4000)
    rates = {}
    for d, cal in calibrations.items():
        gen = sgreward.RewardGenerator.from_config(cal.config)
        alarms = sum(bool(gen.evaluate_action(b).active.any()) for b in held[1:])
        rates[d] = alarms / (len(held) - 1)
        assert rates[d] <= 2 * cal.false_alarm, rates
        assert cal.measured <= 2 * cal.false_alarm
    print(rates)


def test_cli_directions_auto_reports_the_choice(tmp_path: Path, capsys):
    data = np.concatenate(synthetic(3).actions(600))
    log = tmp_path / "normal.csv"
    log.write_text(
        ",".join(NAMES) + "\n" + "\n".join(",".join(repr(float(v)) for v in row) for row in data)
    )
    base = tmp_path / "base.toml"
    base.write_text(sgreward.dump_config(linear_base()))
    out = tmp_path / "cal" / "sensors.toml"
    argv = ["calibrate", str(log), "--out", str(out), "--inputs-per-action", "100",
            "--range", "bump=0:1", "--false-alarm", "1e-2", "--config", str(base),
            "--no-plot", "--directions", "auto"]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "Eq. 1 directions: vibration both (its normal readings have room below them)" in printed
    assert "bump above (silent: its readings sit at the floor of its range)" in printed
    config = sgreward.load_config(out)
    assert [s.direction for s in config.sensors] == ["both", "both", "both", "above"]
    summary = json.loads((out.parent / "calibration.json").read_text())
    assert summary["directions"]["temperature"] == "both"
    assert summary["sensors"][1]["magnitude_threshold_below"] < summary["sensors"][1]["level"]
    assert "## Directions of Eq. 1" in (out.parent / "calibration.md").read_text()
    # the reference engine implements the paper's Eq. 1 only: refused, not silently wrong
    assert main(["evaluate", str(log), "--config", str(out), "--inputs-per-action", "100",
                 "--engine", "reference", "--out", str(tmp_path / "e")]) == 2  # fmt: skip
    assert "--engine reference implements Eq. 1 upwards only" in capsys.readouterr().err
