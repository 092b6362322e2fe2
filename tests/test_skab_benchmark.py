"""benchmarks/skab.py: the leaderboard's protocol, its scoring, and a run on two files."""

from __future__ import annotations

import csv
import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "datasets" / "skab"


def _skab() -> ModuleType:
    spec = importlib.util.spec_from_file_location("skab_benchmark", ROOT / "benchmarks" / "skab.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


skab = _skab()


def test_pointwise_scores_pool_over_files() -> None:
    # file 1: 6 points, anomalies at 3-5; flags at 2-4: TP 2, FP 1, FN 1, TN 2
    # file 2: 4 normal points, one flagged: FP 1, TN 3
    true = [np.array([0, 0, 0, 1, 1, 1]), np.array([0, 0, 0, 0])]
    pred = [np.array([0, 0, 1, 1, 1, 0]), np.array([0, 1, 0, 0])]
    scores = skab.pointwise(true, pred)
    assert scores["far"] == pytest.approx(100 * 2 / 7)  # FP 2 of 7 normal points
    assert scores["mar"] == pytest.approx(100 * 1 / 3)  # FN 1 of 3 anomalous points
    assert scores["f1"] == pytest.approx(2 * 2 / (2 * 2 + 2 + 1))
    # flagging everything: FAR 100, MAR 0, F1 2 TP / (2 TP + FP)
    everything = skab.pointwise(true, [np.ones(6), np.ones(4)])
    assert (everything["far"], everything["mar"]) == (100.0, 0.0)
    assert everything["f1"] == pytest.approx(6 / (6 + 7))
    with pytest.raises(ValueError, match="differ in length"):
        skab.pointwise(true, [np.ones(5), np.ones(4)])


def test_rolling_median_and_t_squared_on_a_hand_made_series() -> None:
    np.testing.assert_array_equal(
        skab.rolling_median(np.array([1.0, -1.0, 1.0, 1.0, -1.0]), 3)[2:], [1.0, 1.0, 1.0]
    )
    assert np.isnan(skab.rolling_median(np.array([1.0, 2.0]), 3)).all()
    rng = np.random.default_rng(0)
    train = rng.normal(size=(400, 3))
    test = rng.normal(size=(60, 3))
    test[30:45] += 8.0  # a collective anomaly of 15 points
    flags = skab.t_squared(train, test)
    assert flags[:4].sum() == 0  # the median of 5 is not defined yet
    assert flags[34:45].all()  # inside the anomaly, once the median sees 3 of its points
    assert flags[:30].sum() + flags[47:].sum() == 0


def test_the_rule_uses_the_anomaly_free_rates_only() -> None:
    settings = [skab.Setting("a", 0.01, 5), skab.Setting("b", 0.05, 5), skab.Setting("c", 0.05, 10)]
    # b and c keep their promise on anomaly-free.csv (<= 2x): the larger rate, shorter action
    assert skab.choose({"a": 3.0, "b": 9.0, "c": 10.0}, settings) == "b"
    assert skab.choose({"a": 1.0, "b": 11.0, "c": 10.0}, settings) == "c"
    # none does: the lowest FAR there
    assert skab.choose({"a": 50.0, "b": 40.0, "c": 60.0}, settings) == "b"


@pytest.mark.skipif(not (SHARED / "valve1").is_dir(), reason="the shared SKAB copy is absent")
def test_benchmark_on_two_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    setting = "rate 0.05, 10 rows"
    argv = ["--data", str(SHARED), "--out", str(tmp_path), "--files", "2",
            "--settings", setting, "--figure", str(tmp_path / "skab.png")]  # fmt: skip
    assert skab.main(argv) == 0
    summary = json.loads((tmp_path / "skab.json").read_text())
    assert summary["files"] == ["valve1/0", "valve1/1"]
    assert summary["chosen"] == setting  # the only setting tried
    (row,) = summary["settings"]
    assert row["setting"] == setting
    assert row["requested_rate"] == 0.05
    for key in ("far", "mar"):
        assert 0.0 <= row[key] <= 100.0
    assert 0.0 <= row["f1"] <= 1.0
    assert [f["file"] for f in row["files"]] == ["valve1/0", "valve1/1"]
    # the scores are the pooled flags': recompute them from the two files
    files, _ = skab.skab_files(SHARED)
    flags = [skab.sgr_flags(f.train, f.test, skab.SETTINGS[4])[0] for f in files[:2]]
    again = skab.pointwise([f.labels for f in files[:2]], flags)
    assert again["far"] == pytest.approx(row["far"])
    assert again["mar"] == pytest.approx(row["mar"])
    for name in ("Isolation forest", "T-squared"):
        assert 0.0 <= summary["checks"][name]["far"] <= 100.0
    assert (tmp_path / "skab.png").stat().st_size > 0
    with (tmp_path / "skab_files.csv").open(newline="") as fh:
        per_file = list(csv.DictReader(fh))
    assert [(r["setting"], r["file"]) for r in per_file] == [
        (setting, "valve1/0"),
        (setting, "valve1/1"),
    ]
    assert [float(r["far"]) for r in per_file] == [f["far"] for f in row["files"]]
    assert setting in capsys.readouterr().out
