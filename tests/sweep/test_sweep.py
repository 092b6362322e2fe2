"""Sweeps: sweep files, tasks, backends (loky and a Dask LocalCluster), kill and resume."""

from __future__ import annotations

import csv
import json
import sys
import tracemalloc

import pytest

from _support import ROOT
from _support.cli_files import write_methods_sweep as _write
from sgreward.errors import ConfigError
from sgreward.experiment.fidelity import rank_key
from sgreward.sweep import load_sweep, run_sweep, sweep_from_dict, write_sweep
from sgreward.sweep._report import cell_summaries
from sgreward.sweep.run import _task_for


def test_shipped_sweep_files_load():
    rec = load_sweep(ROOT / "configs/sweeps/reconstruction.toml")
    assert len(rec.cells) == 2 * 2 * 3 * 4 * 2 * 2
    keys = {_task_for(c, s).key for c in rec.cells for s in rec.seeds}
    assert len(keys) == 48 * 3  # label and probe are read from the same runs
    sens = load_sweep(ROOT / "configs/sweeps/sensitivity.toml")
    assert sens.mode == "one-at-a-time"
    assert sens.cells[0].label == "base"
    assert len(sens.cells) == 1 + 2 + 2 + 1 + 2 + 2 + 2 + 2 + 1 + 1  # the base, then each value


def test_fields_reach_the_config_the_readings_and_the_settings():
    spec = sweep_from_dict(
        {
            "sweep": {"seeds": [3, 4], "mode": "one-at-a-time"},
            "vary": {
                "integration.logarithmic.rho": {"start": 0.1, "stop": 10, "num": 3, "log": True},
                "sensor.vibration.delta0": [4.0],
                "sensor.temperature.predictor.window": [7],
                "predictor.units": ["raw"],
                "experiment.collision": ["whole"],
                "settings.trials": [20],
            },
        }
    )
    by_label = {c.label: c for c in spec.cells}
    assert [c.config.logarithmic.rho for c in spec.cells[1:4]] == [0.1, 1.0, 10.0]
    vib = by_label["sensor.vibration.delta0=4"].config.sensors[0]
    assert vib.name == "vibration"
    assert vib.delta0 == 4.0
    temp = by_label["sensor.temperature.predictor.window=7"].config.sensors[1]
    assert temp.predictor.window == 7
    assert {s.predictor.units for s in by_label["predictor.units=raw"].config.sensors} == {"raw"}
    assert by_label["experiment.collision=whole"].settings.readings.collision == "whole"
    assert by_label["settings.trials=20"].settings.trials == 20
    assert all(c.settings.seeds == (3, 4) for c in spec.cells)


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ({"sweeps": {}}, "unknown table"),
        ({"sweep": {"mode": "random"}}, "mode must be one of"),
        ({"sweep": {"seeds": 0}}, "seeds must be in"),
        ({"sweep": {"sped": 1}}, "unknown field"),
        ({"vary": {"gamma_e": []}}, "at least one value"),
        ({"vary": {"gamma_e": {"start": 0, "stop": 1}}}, "missing"),
        ({"vary": {"gamma_e": {"start": 0, "stop": 1, "num": 3, "log": True}}}, "start, stop > 0"),
        ({"vary": {"gamma_e": [-1.0]}}, "cell gamma_e=-1: "),
        ({"vary": {"sensor.smell.n": [0.1]}}, "no sensor 'smell'"),
        ({"vary": {"experiment.label": ["exit"]}}, "label"),
        ({"vary": {"settings.trials": [0]}}, "trials"),
        ({"vary": {"settings.speed": [1]}}, "unknown field(s) ['speed']"),
        ({"vary": {"integration.logarithmic.rh": [1.0]}}, "rh"),
        ({"sweep": {"methods": ["Manual9"]}}, "PrevSGR, PropSGR, got 'Manual9'"),
    ],
)
def test_bad_sweep_files_name_the_problem(doc, message):
    with pytest.raises(ConfigError, match=None) as info:
        sweep_from_dict(doc, source="bad.toml")
    assert message in str(info.value)
    assert str(info.value).startswith("bad.toml: ")


def test_sweep_md_counts_the_eight_results_per_cell(tmp_path):
    spec = load_sweep(_write(tmp_path, trials=30))
    result = run_sweep(spec, tmp_path / "out", jobs=1, progress=False)
    write_sweep(result, tmp_path / "out", plots=False)
    md = (tmp_path / "out" / "sweep.md").read_text()
    assert "| R1-R8 | results held |" in md
    with (tmp_path / "out" / "results.csv").open() as f:
        rows = [r for r in csv.DictReader(f) if r["method"] == "PropSGR"]  # one per cell, seed
    assert {r["R3"] for r in rows} == {""}  # needs PrevSGR
    per_cell = {
        c.label: sum(int(r["R1"]) for r in rows if r["label"] == c.label) for c in spec.cells
    }
    assert "all converge" not in md  # the claims of earlier versions are gone from it
    for entry in cell_summaries(result):
        found = entry["fidelity"]["results"]
        # only PropSGR and Manual2 ran: R1 and R2 are counted, the others need a design
        assert [r["holds"] is None for r in found.values()] == [False] * 2 + [True] * 6
        r1, r2 = found["R1"]["seeds_holding"], found["R2"]["seeds_holding"]
        assert per_cell[entry["cell"].label] == r1  # the pooled count is the seeds' sum
        held = sum(bool(r["holds"]) for r in found.values())
        row = f"| {r1} {r2} n/a n/a n/a n/a n/a n/a | {held} |"
        assert f"| {entry['cell'].label} |" in md
        assert row in md.split(entry["cell"].label)[1]
    assert "default's rule" not in md  # no score without both SGR designs


def test_sweep_md_names_the_first_cell_by_the_defaults_rule(tmp_path):
    designs = '["Manual1", "Manual2", "PrevSGR", "PropSGR"]'
    result = run_sweep(load_sweep(_write(tmp_path, 10, designs)), tmp_path / "o", progress=False)
    write_sweep(result, tmp_path / "o", plots=False)
    md = (tmp_path / "o" / "sweep.md").read_text()
    fids = {e["cell"].label: e["fidelity"] for e in cell_summaries(result)}
    first = min(fids, key=lambda c: rank_key(fids[c]["results_held"], fids[c]["score"]))
    held = fids[first]["results_held"]
    assert f"rule (the most results held, then the score): **{first}** ({held} of 8" in md


def test_a_changed_sweep_file_is_refused_unless_allowed(tmp_path):
    out = tmp_path / "out"
    run_sweep(load_sweep(_write(tmp_path, trials=3)), out, jobs=1, progress=False)
    changed = tmp_path / "changed.toml"
    text = _write(tmp_path, trials=3).read_text()
    changed.write_text(text.replace("[0.01, 0.02]", "[0.01, 0.03]"))
    spec = load_sweep(changed)
    with pytest.raises(ConfigError, match="different sweep"):
        run_sweep(spec, out, jobs=1, progress=False)
    result = run_sweep(spec, out, jobs=1, progress=False, allow_changed=True)
    assert (result.ran, result.total) == (2, 4)  # gamma_e = 0.01 was reused


def test_dask_without_distributed_says_how_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    spec = load_sweep(_write(tmp_path))
    with pytest.raises(ConfigError, match=r"pip install 'sgreward\[dask\]'"):
        run_sweep(spec, tmp_path / "out", backend="dask", progress=False)


def test_a_corrupt_task_file_is_run_again_and_counted(tmp_path):
    spec = load_sweep(_write(tmp_path, trials=3))
    out = tmp_path / "out"
    run_sweep(spec, out, jobs=1, progress=False)
    victim = sorted((out / "tasks").glob("*.json"))[0]
    good = victim.read_bytes()
    victim.write_bytes(b"not a task file")
    again = run_sweep(spec, out, jobs=1, progress=False)
    assert (again.ran, again.rejected) == (1, 1)
    assert victim.read_bytes() == good  # the same bytes, run again
    assert json.loads((out / "sweep.json").read_text())["rejected_task_files"] == 1


# ------------------------------------------------------------------ caps before work
def _peak_mb(fn) -> float:  # type: ignore[no-untyped-def]
    tracemalloc.start()
    try:
        fn()
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return peak / 1e6


@pytest.mark.parametrize(
    ("doc", "field", "message"),
    [
        (
            {"vary": {k: {"start": 0.1, "stop": 1, "num": 1000} for k in ("gamma_e", "a", "b")}},
            "vary",
            "1000000000 cells in grid mode",
        ),
        (
            {
                "sweep": {"mode": "one-at-a-time"},
                "vary": {f"f{i}": {"start": 0.1, "stop": 1, "num": 10_000} for i in range(11)},
            },
            "vary",
            "110001 cells in one-at-a-time mode",
        ),
        ({"sweep": {"seeds": list(range(20_000))}}, "seeds", "20000 seeds, at most 10000"),
        (
            {
                "sweep": {"seeds": 10_000},
                "vary": {"gamma_e": [0.01 + i * 1e-5 for i in range(200)]},
            },
            "seeds",
            "200 cells x 10000 seeds = 2000000 tasks",
        ),
        ({"sweep": {"seeds": [0, True]}}, "seeds", "integers only"),
    ],
)
def test_sweep_sizes_are_capped_from_the_counts_before_any_work(doc, field, message):
    """Old code: 10^9 cells passed 3 GB before the cap; one-at-a-time and lists had none."""
    caught: list[ConfigError] = []

    def load() -> None:
        try:
            sweep_from_dict(doc, source="big.toml")
        except ConfigError as exc:
            caught.append(exc)

    peak = _peak_mb(load)
    assert len(caught) == 1
    text = str(caught[0])
    assert text.startswith("big.toml: ")
    assert message in text
    assert "\n" not in text
    assert caught[0].field == field
    assert peak < 100, f"{peak:.0f} MB allocated before the refusal"
