"""Tails that cannot vanish: a fitted threshold beyond what the data support is capped."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import sgreward
from _support import linear_base
from sgreward.calibration import fit_calibration
from sgreward.calibration._tail import CAP_FACTOR, tail_quantile
from sgreward.cli import main


def _heavy(n_actions: int, seed: int, a: float = 0.7) -> list[np.ndarray]:
    """A bounded vibration and a load with Pareto noise (shape a: the heavier, the lower)."""
    rng = np.random.default_rng(seed)
    return [
        np.column_stack([2.0 + 0.5 * rng.uniform(-1.0, 1.0, 100), 10.0 + rng.pareto(a, 100)])
        for _ in range(n_actions)
    ]


@pytest.fixture(scope="module")
def heavy() -> sgreward.calibration.Calibration:
    return fit_calibration(
        _heavy(2000, 0), ["vibration", "load"], false_alarm=1e-3, base=linear_base()
    )


def test_tail_quantile_caps_a_heavy_tail_at_the_empirical_bound():
    rng = np.random.default_rng(2)
    x = rng.pareto(0.5, 3000)
    est = tail_quantile(x, 1e-4)
    median, largest = float(np.median(x)), float(x.max())
    assert est.method == "capped"
    assert est.fitted is not None
    assert est.fitted > est.bound
    assert est.bound == pytest.approx(median + CAP_FACTOR * (largest - median))
    assert est.value == est.bound
    # a light tail is not touched: exponential maxima extrapolate as before
    light = tail_quantile(rng.exponential(1.0, 20_000), 2e-5)
    assert light.method == "gpd"
    assert light.fitted is not None
    assert light.value == max(light.fitted, light.largest)
    assert tail_quantile(rng.exponential(1.0, 20_000), 1e-2).method == "empirical"
    flat = tail_quantile(np.zeros(500), 1e-4)  # ties at the top: the largest value
    assert (flat.method, flat.value) == ("empirical", 0.0)


def test_a_pareto_sensor_at_1e_3_has_no_test_silently_off(heavy):
    load = heavy.sensors[1]
    assert load.methods["magnitude"] == "capped"
    assert load.methods["predictability"] == "capped"
    assert heavy.sensors[0].capped == []  # the bounded vibration: nothing capped
    assert ("load", "magnitude") in heavy.capped
    for test in ("magnitude", "predictability"):
        tail = load.tails[("magnitude", "predictability").index(test)]
        assert tail is not None
        assert tail.fitted is not None
        assert tail.value <= tail.bound < tail.fitted
    # the magnitude test fires on a level between the capped and the fitted threshold,
    # which the fitted one would have let through
    theta, fitted = load.theta, load.tails[0].fitted  # type: ignore[union-attr]
    level = 1.2 * theta
    assert level < fitted
    gen = sgreward.RewardGenerator.from_config(heavy.config)
    normal = _heavy(200, 1)
    for block in normal:
        gen.evaluate_action(block)
    block = normal[0].copy()
    block[:, 1] = level
    assert gen.copy().evaluate_action(block).active[1]
    # and a spike beyond the capped error threshold is caught by Eq. 4
    block = normal[1].copy()
    block[60, 1] = block[59, 1] + 1.5 * load.error
    assert gen.copy().evaluate_action(block).active[1]
    # false alarms are still below the rate, held out
    held = _heavy(1000, 3)
    alarms = sum(bool(gen.evaluate_action(b).active.any()) for b in held)
    assert alarms / len(held) <= 2e-3


def test_cli_reports_the_cap_on_stderr_and_in_the_report_and_strict_fails(tmp_path: Path, capsys):
    data = np.concatenate(_heavy(600, 5))
    log = tmp_path / "normal.csv"
    lines = ["vibration,load", *(f"{float(a)!r},{float(b)!r}" for a, b in data)]
    log.write_text("\n".join(lines) + "\n")
    base = tmp_path / "base.toml"
    base.write_text(sgreward.dump_config(linear_base()))
    out = tmp_path / "cal" / "sensors.toml"
    argv = ["calibrate", str(log), "--out", str(out), "--inputs-per-action", "100",
            "--false-alarm", "1e-3", "--config", str(base), "--no-plot"]  # fmt: skip
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "sensor 'load', magnitude test: the fitted tail put the threshold" in err
    assert "capped at the empirical bound" in err
    md = (out.parent / "calibration.md").read_text()
    assert "## Capped thresholds" in md
    summary = json.loads((out.parent / "calibration.json").read_text())
    load = summary["sensors"][1]
    assert load["method"]["magnitude"] == "capped"
    assert load["tails"]["magnitude"]["fitted"] > load["tails"]["magnitude"]["bound"]
    assert {"sensor": "load", "test": "magnitude"} in summary["capped"]
    assert summary["sensors"][0]["method"]["magnitude"] in ("empirical", "gpd")
    assert main([*argv, "--strict"]) == 1
    assert "--strict: " in capsys.readouterr().err
    assert sgreward.load_config(out).sensor_names == ("vibration", "load")
