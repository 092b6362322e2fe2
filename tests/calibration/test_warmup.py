"""Warm start: actions before a sensor's predictor has a full history are never alarms."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import sgreward
from _support import linear_base
from sgreward import PredictorSpec, SensorSpec
from sgreward.calibration import fit_calibration
from sgreward.calibration.fit import warmup_actions
from sgreward.cli import main
from sgreward.replay import evaluate_log
from sgreward.replay.actions import warming_up
from sgreward.testing.synthetic import SYNTHETIC_SENSORS, SyntheticRobot


def _write(path: Path, data: np.ndarray, names: tuple[str, ...]) -> Path:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        w.writerows([[repr(float(v)) for v in row] for row in data])
    return path


def test_the_warm_up_rule():
    spec = SensorSpec("x", 0.0, 1.0, predictor=PredictorSpec(kind="linear", history=100))
    assert warming_up(spec, 0)
    assert warming_up(spec, 99)
    assert not warming_up(spec, 100)
    last = SensorSpec("x", 0.0, 1.0, predictor=PredictorSpec(kind="last"))
    assert warming_up(last, 0)
    assert not warming_up(last, 1)
    assert warmup_actions([100] * 5, spec) == 1
    assert warmup_actions([25] * 10, spec) == 4
    assert warmup_actions([30] * 2, spec) == 2  # never leaves the warm-up
    assert warmup_actions([100] * 5, last) == 1


def test_the_first_action_is_never_an_alarm_because_of_missing_history(tmp_path: Path, capsys):
    """A threshold that has seen no data (delta0 far below the readings) fires at once."""
    spec = SensorSpec("load", 0.0, 10.0, delta0=0.0, predictor=PredictorSpec(kind="last"))
    config = sgreward.SGRConfig(sensors=(spec,))
    rng = np.random.default_rng(0)
    data = 6.0 + 0.1 * rng.standard_normal((300, 1))
    log = _write(tmp_path / "log.csv", data, ("load",))
    gen = sgreward.RewardGenerator.from_config(config)
    records = list(evaluate_log(log, gen, inputs_per_action=100))
    first = records[0]
    assert first.result.active[0]  # E_M < 0.5: the readings lie far above delta0
    assert first.warming
    assert not first.alarm
    assert not records[1].warming  # what follows is judged as it is
    conf = tmp_path / "c.toml"
    conf.write_text(sgreward.dump_config(config))
    out = tmp_path / "out"
    argv = ["evaluate", str(log), "--config", str(conf), "--inputs-per-action", "100"]
    assert main([*argv, "--out", str(out), "--no-plot"]) == 0
    assert "warming up: 1 actions (never counted as alarms; 1 of them" in capsys.readouterr().out
    with (out / "actions.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert (rows[0]["active_load"], rows[0]["warming_up"], rows[0]["alarm"]) == ("1", "1", "0")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["alarms"] == sum(r["alarm"] == "1" for r in rows)
    assert summary["warming_up_actions"] == 1
    assert summary["warmup_danger_not_counted"] == 1


@pytest.mark.parametrize("inputs_per_action", [100, 20])
def test_a_calibrated_evaluate_run_never_alarms_on_its_first_actions(
    tmp_path: Path, inputs_per_action: int
) -> None:
    robot = SyntheticRobot(np.random.default_rng(1), n_inputs=inputs_per_action)
    n_actions = 300 * 100 // inputs_per_action
    cal = fit_calibration(
        robot.actions(n_actions), robot.sensors(), false_alarm=1e-2, base=linear_base()
    )
    assert cal.warmup == 100 // inputs_per_action  # the linear predictor's H = 100
    assert all(s.warmup == cal.warmup for s in cal.sensors)
    data = np.concatenate(robot.actions(50))
    log = _write(tmp_path / "held.csv", data, SYNTHETIC_SENSORS)
    gen = sgreward.RewardGenerator.from_config(cal.config)
    records = list(evaluate_log(log, gen, inputs_per_action=inputs_per_action))
    assert [r.warming for r in records[: cal.warmup + 1]] == [True] * cal.warmup + [False]
    assert not any(r.alarm for r in records[: cal.warmup])


def test_calibrate_writes_the_warm_up_it_measured(tmp_path: Path) -> None:
    robot = SyntheticRobot(np.random.default_rng(2), n_inputs=25)
    log = _write(tmp_path / "normal.csv", np.concatenate(robot.actions(800)), SYNTHETIC_SENSORS)
    base = tmp_path / "base.toml"
    base.write_text(sgreward.dump_config(linear_base()))
    out = tmp_path / "cal" / "sensors.toml"
    argv = [
        "calibrate",
        str(log),
        "--out",
        str(out),
        "--inputs-per-action",
        "25",
        "--range",
        "bump=0:1",
        "--false-alarm",
        "1e-2",
        "--config",
        str(base),
        "--no-plot",
    ]
    assert main(argv) == 0  # fmt: skip
    summary = json.loads((out.parent / "calibration.json").read_text())
    assert summary["warmup_actions"] == 4
    assert [s["warmup_actions"] for s in summary["sensors"]] == [4] * 4
    assert "The first 4 actions are a warm-up" in (out.parent / "calibration.md").read_text()
