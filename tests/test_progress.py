"""What a user sees during long runs: one line per finished unit when stderr is a file, a
notice before numba compiles, a note when --out already holds results, and small sweeps."""

from __future__ import annotations

import io

import pytest

from sgreward._progress import Progress, RunClock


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
