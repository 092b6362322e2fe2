"""The Optuna search over the readings (sgreward.sweep.search) on a toy space: 2 x 2 cells,
2 seeds, a few trials; validation of search files; a search stopped by SIGKILL resumes to
the same trials and the same chosen candidate as one that ran through."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from _support import ROOT
from _support.cli_files import SEARCH_TOY as TOY
from sgreward import ConfigError
from sgreward.sweep import load_sweep
from sgreward.sweep.search import load_search, run_search, search_from_dict

pytest.importorskip("optuna")

START = 'start = [{ delta_scope = "episode", "experiment.truncation" = "terminal" }]\n'


def test_start_candidates_are_tried_first(tmp_path):
    path = tmp_path / "toy.toml"
    path.write_text(TOY.replace("sampler_seed = 5\n", "sampler_seed = 5\n" + START))
    spec = load_search(path)
    report = run_search(spec, tmp_path / "out", jobs=1, progress=False)
    import optuna

    study = optuna.load_study(
        study_name="sgreward-search", storage=f"sqlite:///{tmp_path / 'out' / 'study.sqlite3'}"
    )
    first = min(study.trials, key=lambda t: t.number)
    assert first.params == {"delta_scope": "episode", "experiment.truncation": "terminal"}
    assert len(report["screened"]) == 3


CONFIGS = ROOT / "configs"


@pytest.mark.parametrize(
    "path", sorted((CONFIGS / "searches").glob("*.toml")), ids=lambda p: p.name
)
def test_every_shipped_search_file_is_valid(path):
    spec = load_search(path)
    assert spec.trials > 0
    assert spec.space
    for candidate in spec.start:
        assert set(candidate) == set(spec.space)


@pytest.mark.parametrize("path", sorted((CONFIGS / "sweeps").glob("*.toml")), ids=lambda p: p.name)
def test_every_shipped_sweep_file_is_valid(path):
    assert load_sweep(path).cells


def _toy(tmp_path: Path) -> Path:
    path = tmp_path / "toy.toml"
    path.write_text(TOY)
    return path


def test_toy_search_scores_every_trial_and_chooses_the_best(tmp_path):
    spec = load_search(_toy(tmp_path))
    lines: list[str] = []
    report = run_search(spec, tmp_path / "out", on_trial=lines.append, jobs=1, progress=False)
    assert len(report["screened"]) == 3
    assert len(lines) == 4  # three trials, one confirmation
    for entry in report["screened"]:
        assert set(entry["values"]) == {"delta_scope", "experiment.truncation"}
        assert 0 <= entry["held"] <= 8
        assert set(entry["results"]) == {f"R{k}" for k in range(1, 9)}
    ranked = [(-e["held"], e["score"]) for e in report["screened"]]
    assert ranked == sorted(ranked)
    chosen = report["chosen"]
    assert chosen["values"] == report["screened"][0]["values"]
    assert (tmp_path / "out" / "study.sqlite3").is_file()
    assert "| delta_scope |" in (tmp_path / "out" / "search.md").read_text()
    saved = json.loads((tmp_path / "out" / "search.json").read_text())
    assert saved["chosen"]["values"] == chosen["values"]
    # a second call reruns nothing: every task is cached, the study already complete
    tasks = sorted((tmp_path / "out" / "runs" / "tasks").iterdir())
    mtimes = [p.stat().st_mtime_ns for p in tasks]
    again = run_search(spec, tmp_path / "out", jobs=1, progress=False)
    assert again["screened"] == report["screened"]
    assert [p.stat().st_mtime_ns for p in tasks] == mtimes


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ({"space": {}}, r"\[space\] is empty"),
        ({"space": {"gamma_e": {"low": 0.1, "high": 0.01}}}, "low < high"),
        ({"space": {"gamma_e": {"low": 0.0, "high": 0.1, "log": True}}}, "log = true"),
        ({"space": {"gamma_e": "x"}}, "give"),
        ({"search": {"trials": 0}, "space": {"gamma_e": [0.02]}}, "trials"),
        ({"search": {"bogus": 1}, "space": {"gamma_e": [0.02]}}, "unknown field"),
        ({"space": {"delta_scope": ["trial"]}}, "delta_scope"),
        ({"space": {"experiment.map": ["nowhere"]}}, "nowhere"),
        ({"extra": {}}, "unknown table"),
        ({"search": {"start": [{"rho": 1}]}, "space": {"gamma_e": [0.02]}}, "not fields"),
        ({"search": {"start": [{"gamma_e": -1}]}, "space": {"gamma_e": [0.02]}}, "gamma_e"),
    ],
)
def test_bad_search_files_are_refused_before_any_work(doc, message):
    with pytest.raises(ConfigError, match=message):
        search_from_dict(doc, source="s.toml")


def test_combinations_the_config_refuses_are_pruned_not_fatal(tmp_path):
    path = tmp_path / "toy.toml"
    space = '[space]\ndelta_update = ["action", "input"]\ndelta_scope = ["action"]\n'
    path.write_text(TOY.split("[space]")[0] + space)
    report = run_search(load_search(path), tmp_path / "out", jobs=1, progress=False)
    assert len(report["screened"]) == 3  # (action, action) is refused: only (input, action)
    assert all(t["values"]["delta_update"] == "input" for t in report["screened"])
