"""Runs killed mid-way resume to the same result, and leave no workers or locks behind."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from _support.cli_files import METHODS_SWEEP as TINY
from _support.cli_files import SEARCH_TOY as TOY
from _support.cli_files import write_sweep as _write_sweep
from sgreward._io import LOCK_NAME, folder_lock

pytest.importorskip("optuna")


def test_killed_sweep_resumes_with_the_missing_tasks_only(tmp_path):
    sweep = tmp_path / "slow.toml"
    sweep.write_text(
        TINY.format(trials=40, methods='["Manual2", "PropSGR"]').replace(
            "[0.01, 0.02]", "[0.005, 0.01, 0.02, 0.04]"
        )
    )
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "sgreward", "sweep", str(sweep), "--out", str(out)]
    proc = subprocess.Popen(
        [*cmd, "--jobs", "1", "--no-progress", "--no-plots"],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    tasks = out / "tasks"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if tasks.is_dir() and len(list(tasks.glob("*.json"))) >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep ended before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    done = {p.name: p.read_bytes() for p in tasks.glob("*.json")}
    assert 2 <= len(done) < 8
    assert not (out / "results.csv").exists()
    rerun = subprocess.run(
        [*cmd, "--jobs", "2", "--no-progress", "--no-plots"],
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )
    assert f"ran {8 - len(done)} of 8 tasks ({len(done)} were done)" in rerun.stdout
    for name, data in done.items():  # finished tasks were kept, not rerun
        assert (tasks / name).read_bytes() == data
    assert not [p for p in tasks.iterdir() if p.suffix == ".tmp"]
    clean = tmp_path / "clean"
    subprocess.run(
        [*cmd[:-1], str(clean), "--jobs", "2", "--no-progress", "--no-plots"],
        capture_output=True,
        timeout=600,
        check=True,
    )
    assert (out / "results.csv").read_bytes() == (clean / "results.csv").read_bytes()


def _toy(tmp_path: Path) -> Path:
    path = tmp_path / "toy.toml"
    path.write_text(TOY)
    return path


def _complete_trials(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(db) as con:
            return int(
                con.execute("select count(*) from trials where state = 'COMPLETE'").fetchone()[0]
            )
    except sqlite3.Error:
        return 0


def _search_cli(toy: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "sgreward", "search", str(toy), "--out", str(out), "--jobs", "1"]


def test_search_killed_after_a_trial_resumes_to_the_same_result(tmp_path):
    toy = _toy(tmp_path)
    through = tmp_path / "through"
    subprocess.run(_search_cli(toy, through), check=True, capture_output=True, timeout=600)
    killed = tmp_path / "killed"
    proc = subprocess.Popen(
        _search_cli(toy, killed),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.monotonic() + 600
    while _complete_trials(killed / "study.sqlite3") < 1 and time.monotonic() < deadline:
        if proc.poll() is not None:
            break
        time.sleep(0.2)
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    subprocess.run(_search_cli(toy, killed), check=True, capture_output=True, timeout=600)
    a = json.loads((through / "search.json").read_text())
    b = json.loads((killed / "search.json").read_text())
    assert [t["values"] for t in a["screened"]] == [t["values"] for t in b["screened"]]
    assert [t["score"] for t in a["screened"]] == [t["score"] for t in b["screened"]]
    assert a["chosen"]["values"] == b["chosen"]["values"]


# ------------------------------------------------------------------ orphans
def _descendants(pid: int) -> set[int]:
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[0] != "Z":
                parents[int(entry.name)] = int(fields[1])
    found: set[int] = set()
    frontier = {pid}
    while frontier:
        frontier = {c for c, p in parents.items() if p in frontier} - found
        found |= frontier
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
@pytest.mark.parametrize("backend", ["loky", "dask"])
def test_sweep_workers_die_with_a_parent_killed_by_sigkill(tmp_path, backend):
    """Old code (loky): workers and resource trackers lived on for 150-420 s."""
    if backend == "dask":
        pytest.importorskip("dask.distributed")
    sweep = _write_sweep(tmp_path, trials=1000, values="[0.005, 0.01, 0.02, 0.04]")
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sgreward", "sweep", str(sweep), "--out", str(out),
         "--backend", backend, "--jobs", "2", "--no-progress", "--no-plots"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 180
        seen: set[int] = set()
        while time.monotonic() < deadline:
            assert proc.poll() is None, "the sweep ended before it could be killed"
            seen |= _descendants(proc.pid)
            if (out / "sweep.json").exists() and len(seen) >= 2:
                break
            time.sleep(0.1)
        else:
            raise AssertionError("the workers never started")
        time.sleep(1.0)  # let the pool finish starting (more workers, the tracker)
        seen |= _descendants(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
        deadline = time.monotonic() + 60  # generous: the watchdog polls every 0.2 s
        while time.monotonic() < deadline and any(_alive(p) for p in seen):
            time.sleep(0.1)
        survivors = {p for p in seen if _alive(p)}
        for p in survivors:  # do not leave them to the next tests
            os.kill(p, signal.SIGKILL)
        assert survivors == set()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_killed_holder_releases_the_lock(tmp_path):
    """The kernel drops the flock of a process killed with SIGKILL; the file is reused."""
    out = tmp_path / "out"
    out.mkdir()
    code = (
        "import os, sys, signal; from pathlib import Path; from sgreward._io import folder_lock\n"
        "with folder_lock(Path(sys.argv[1])):\n    os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    subprocess.run([sys.executable, "-c", code, str(out)], timeout=120, check=False)
    assert (out / LOCK_NAME).exists()  # left behind by the killed holder
    with folder_lock(out):
        pass
    assert not (out / LOCK_NAME).exists()
