"""Worker pools (loky, Dask): the same bytes whatever the number of workers or the backend."""

from __future__ import annotations

import json

import pytest

import sgreward
from _support.cli_files import write_methods_sweep as _write
from sgreward.cli import main
from sgreward.envs import default_map
from sgreward.experiment import ExperimentSettings, run_experiment
from sgreward.experiment.report import write_reproduction
from sgreward.sweep import load_sweep, run_sweep, write_sweep


def test_loky_and_dask_give_identical_results_csv(tmp_path):
    pytest.importorskip("dask.distributed")
    sweep = _write(tmp_path)
    outs = {}
    for backend in ("loky", "dask"):
        out = tmp_path / backend
        argv = [str(sweep), "--out", str(out), "--backend", backend, "--jobs", "2"]
        assert main(["sweep", *argv, "--no-progress", "--no-plots"]) == 0
        outs[backend] = (out / "results.csv").read_bytes()
    assert outs["loky"] == outs["dask"]
    rows = outs["loky"].decode().splitlines()
    assert len(rows) == 1 + 2 * 2 * 2  # header + cells x seeds x designs
    assert rows[0].startswith("cell,label,gamma_e,seed,method,ideal,")


def test_one_worker_and_two_agree_and_a_rerun_runs_nothing(tmp_path, capsys):
    spec = load_sweep(_write(tmp_path))
    one = run_sweep(spec, tmp_path / "one", jobs=1, progress=False)
    two = run_sweep(spec, tmp_path / "two", jobs=2, progress=False)
    write_sweep(one, tmp_path / "one", plots=False)
    write_sweep(two, tmp_path / "two", plots=True)
    csv_one, csv_two = (tmp_path / d / "results.csv" for d in ("one", "two"))
    assert csv_one.read_bytes() == csv_two.read_bytes()
    assert (tmp_path / "two/gamma_e.png").stat().st_size > 0
    assert (one.ran, one.total) == (4, 4)
    again = run_sweep(spec, tmp_path / "one", jobs=2, progress=False)
    assert (again.ran, again.total) == (0, 4)


GRID = default_map()


CONFIG = sgreward.paper_config()


def test_same_seed_same_bytes_and_jobs_do_not_matter(tmp_path):
    settings = ExperimentSettings(trials=12, probes=2, seeds=(3, 4))
    one = run_experiment(settings, CONFIG, GRID, jobs=1, progress=False)
    two = run_experiment(settings, CONFIG, GRID, jobs=2, progress=False)
    write_reproduction(one, tmp_path / "a")
    write_reproduction(two, tmp_path / "b")
    a = (tmp_path / "a" / "summary.json").read_bytes()
    assert a == (tmp_path / "b" / "summary.json").read_bytes()
    assert (tmp_path / "a" / "actions_per_trial.csv").read_bytes() == (
        tmp_path / "b" / "actions_per_trial.csv"
    ).read_bytes()
    summary = json.loads(a)
    assert set(summary) == {"settings", "seeds", "methods", "paper", "fidelity"}
    assert summary["seeds"] == [3, 4]
    for name in ("Manual1", "Manual2", "PrevSGR", "PropSGR"):
        entry = summary["methods"][name]
        assert set(entry["branch_rewards"]) == {
            "((3,b),up)",
            "((5,b),down)",
            "((3,f),up)",
            "((5,f),down)",
        }
        assert set(entry["greedy_paths"]) == {"3", "4"}
        assert entry["greedy_paths"]["3"][0] == "4a"
        assert len(entry["actions_per_trial_mean"]) == 12
        assert 0.0 <= entry["ideal_path_fraction"] <= 1.0
    assert set(summary["methods"]["PropSGR"]["sensor_evaluations"]["((3,b),up)"]) == {
        "vibration",
        "temperature",
        "collision",
    }
