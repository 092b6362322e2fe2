"""What a user sees during long runs: one line per finished unit when stderr is a file, a
notice before numba compiles, a note when --out already holds results, and small sweeps."""

from __future__ import annotations

import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from sgreward._progress import Progress, RunClock
from sgreward.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_progress_writes_one_line_per_unit_with_an_estimate_when_not_a_terminal():
    stream = io.StringIO()
    bar = Progress(3, "run", "runs", None, stream=stream)
    for k in range(3):
        bar.update(f"PropSGR seed {k}")
    bar.close()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 3
    assert "run 1 of 3: PropSGR seed 0; about" in lines[0]
    assert lines[0].endswith("left")
    assert lines[2].endswith("; done")


def test_run_clock_is_silent_at_first_then_writes_trials_done_and_an_estimate():
    stream = io.StringIO()
    quiet = RunClock("PropSGR seed 2", 500, stream=stream)  # 10 s before the first line
    quiet(10)
    assert stream.getvalue() == ""
    clock = RunClock("PropSGR seed 2", 500, after=0.0, every=0.0, stream=stream)
    clock(250)
    (line,) = stream.getvalue().splitlines()
    assert "PropSGR seed 2: trial 250 of 500; about" in line
    assert line.endswith(" left")


@pytest.mark.parametrize("compiled", [True, False])
def test_a_run_reports_its_trials_to_its_clock_in_both_loops(compiled, monkeypatch):
    from sgreward import paper_config
    from sgreward.envs import default_map
    from sgreward.experiment import ExperimentSettings, run_one, runner

    seen: list[int] = []

    class Clock:
        def __init__(self, what: str, total: int) -> None:
            assert (what, total) == ("PropSGR seed 1", 12)

        def __call__(self, done: int) -> None:
            seen.append(done)

    monkeypatch.setattr(runner, "RunClock", Clock)
    settings = ExperimentSettings(trials=12, probes=2)
    run_one("PropSGR", 1, settings, paper_config(), default_map(), compiled, progress=True)
    assert seen == ([10, 12] if compiled else list(range(1, 13)))  # per compiled call


def test_progress_can_be_silenced():
    stream = io.StringIO()
    bar = Progress(2, "task", "tasks", False, stream=stream)
    bar.update("x")
    assert stream.getvalue() == ""


def test_reproduce_with_stderr_to_a_file_logs_every_run_and_the_papers_results(tmp_path, capsys):
    out = tmp_path / "r"
    args = ["reproduce", "--seeds", "2", "--trials", "3", "--probes", "1", "--jobs", "1"]
    assert main([*args, "--methods", "Manual1", "PropSGR", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    runs = [line for line in captured.err.splitlines() if " run " in line and " of 4" in line]
    assert len(runs) == 4
    assert "R1 PropSGR rates ((5,b),down) above ((3,b),up): paper: yes, ours:" in captured.out
    assert main([*args, "--methods", "Manual1", "--out", str(out)]) == 0
    assert "already holds" in capsys.readouterr().err  # a rerun says it replaces old results


def test_sweep_overrides_shrink_a_shipped_sweep_and_say_so(tmp_path, capsys):
    out = tmp_path / "s"
    sweep = str(ROOT / "configs" / "sweeps" / "sensitivity.toml")
    small = ["--seeds", "1", "--trials", "2", "--probes", "1", "--jobs", "1", "--no-plots"]
    status = main(["sweep", sweep, *small, "--out", str(out)])
    assert status == 0
    md = (out / "sweep.md").read_text()
    assert "Run with --seeds 1, --trials 2, --probes 1, overriding the sweep file." in md
    ran = re.search(r"ran (\d+) of (\d+) tasks", capsys.readouterr().out)
    assert ran is not None
    assert len(list((out / "tasks").glob("*.json"))) == int(ran.group(2)) > 10


@pytest.mark.slow
def test_a_cold_numba_cache_announces_the_compile_first(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    code = (
        "import numpy as np, sgreward\n"
        "g = sgreward.RewardGenerator.from_config(sgreward.paper_config())\n"
        "g.evaluate_action(np.ones((3, 3)))\n"
        "print('evaluated', flush=True)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=900
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr.startswith("sgreward: compiling the numba kernels")
    assert done.stderr.count("compiling the numba kernels") == 1


def test_errors_name_the_option_the_user_typed(tmp_path, capsys):
    log = tmp_path / "log.csv"
    log.write_text("a,b\n1,2\n2,3\n")
    status = main(
        ["calibrate", str(log), "--inputs-per-action", "0", "--out", str(tmp_path / "c.toml")]
    )
    assert status == 2
    err = capsys.readouterr().err
    assert "--inputs-per-action must be an integer >= 1, got 0" in err
    assert "inputs_per_action" not in err


def test_calibrate_takes_a_time_column_as_time_as_evaluate_does(tmp_path, capsys):
    import numpy as np

    rng = np.random.default_rng(0)
    rows = ["time,vibration"] + [
        f"{0.02 * k:.2f},{2 + 0.5 * rng.uniform(-1, 1):.4f}" for k in range(4000)
    ]
    log = tmp_path / "log.csv"
    log.write_text("\n".join(rows) + "\n")
    out = tmp_path / "cal.toml"
    args = ["calibrate", str(log), "--inputs-per-action", "20", "--out", str(out)]
    assert main([*args, "--range", "vibration=0:10"]) == 0
    err = capsys.readouterr().err
    assert "column 'time' taken as time" in err
    phases = [line for line in err.splitlines() if "1 sensors, 200 actions:" in line]
    assert len(phases) >= 3  # one line per finished phase of the calibration
    assert phases[-1].endswith("false-alarm rates measured on the log")
    text = out.read_text()
    assert 'name = "vibration"' in text
    assert 'name = "time"' not in text
