"""Signals against ``sgreward reproduce`` in a subprocess (Linux: the tests read /proc).

Whatever moment a signal arrives at, the contract is the same: SIGINT exits 130 and
SIGTERM 143 with a one-line message and no traceback, every worker stops, no temporary
file and no partial result is left; after SIGKILL of the parent the workers die too, and
the next run removes the temporary files the killed one left.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytestmark = [
    pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc"),
]

LONG_RUN = ["--trials", "1000", "--seeds", "8", "--jobs", "2", "--no-progress"]


def _children(pid: int) -> set[int]:
    found = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[1]) == pid and fields[0] != "Z":
            found.add(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _default_sigint() -> None:
    # A suite started as a background job of a non-interactive shell inherits SIGINT
    # ignored, and a program started so rightly keeps it ignored; the run under test
    # gets the default disposition, as from a terminal.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


_STARTED: list[subprocess.Popen[str]] = []


def _start(out: Path, *extra: str) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "sgreward", "reproduce", "--out", str(out), *extra]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )
    _STARTED.append(proc)
    return proc


@pytest.fixture(autouse=True)
def _no_orphans() -> Iterator[None]:
    """Kill a run a failed test left behind (its workers die with it)."""
    yield
    while _STARTED:
        proc = _STARTED.pop()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def _wait_for_workers(proc: subprocess.Popen[str], n: int = 2) -> set[int]:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        workers = _children(proc.pid)
        if len(workers) >= n:
            return workers
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError("the workers never started")


def _wait_gone(pids: set[int], seconds: float = 20.0) -> set[int]:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.05)
    return {p for p in pids if _alive(p)}


def _temp_files(out: Path) -> list[Path]:
    return sorted(out.glob(".*.tmp")) if out.exists() else []


@pytest.mark.parametrize(
    ("signum", "status", "word"),
    [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")],
)
def test_a_signal_stops_the_run_its_workers_and_leaves_nothing(tmp_path, signum, status, word):
    out = tmp_path / "out"
    proc = _start(out, *LONG_RUN)
    workers = _wait_for_workers(proc)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == status, err
    assert word in err, err
    assert "Traceback" not in err, err
    assert _wait_gone(workers) == set()
    assert _temp_files(out) == []
    assert not (out / "summary.json").exists()
    assert not out.exists()  # the run created it and it stayed empty


def _catches(pid: int, signum: int) -> bool:
    status = Path(f"/proc/{pid}/status").read_text()
    caught = int(
        next(line for line in status.splitlines() if line.startswith("SigCgt:")).split()[1], 16
    )
    return bool(caught >> (signum - 1) & 1)


def test_sigint_during_start_up_prints_no_traceback(tmp_path):
    """From the moment ``main`` starts (it catches SIGTERM first), still importing."""
    proc = _start(tmp_path / "out", *LONG_RUN)
    deadline = time.monotonic() + 60
    while not _catches(proc.pid, signal.SIGTERM):
        assert time.monotonic() < deadline, "main() never started"
        time.sleep(0.001)
    # Before main(), the interpreter and the package's own lazy __init__ are starting, and
    # a SIGINT there is Python's (a KeyboardInterrupt during import): not ours to handle.
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    assert "interrupted" in err, err


def test_workers_die_with_a_killed_parent_and_stale_temp_files_are_removed(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    stale = out / ".summary.json.999999999.abcdef.tmp"  # a writer that no longer exists
    stale.write_text("{")
    proc = _start(out, *LONG_RUN)
    workers = _wait_for_workers(proc)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    assert _wait_gone(workers) == set()
    done = subprocess.run(
        [sys.executable, "-m", "sgreward", "reproduce", "--out", str(out),
         "--trials", "3", "--seeds", "1", "--methods", "Manual1", "--jobs", "1", "--no-progress"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert _temp_files(out) == []
    assert (out / "summary.json").exists()


def test_a_signal_during_loky_start_up_is_the_signal_not_loky_s_error(monkeypatch):
    """A signal landing while loky starts its manager thread made loky's own abort raise
    RuntimeError ("cannot join thread before it is started"), a traceback and exit 1; the
    pool raises the signal's exception instead (seen once under pytest-xdist's load)."""
    import joblib

    from sgreward import _pool

    class Racing:
        def __init__(self, **options):
            pass

        def __call__(self, calls):
            try:
                raise KeyboardInterrupt
            except KeyboardInterrupt:
                raise RuntimeError("cannot join thread before it is started") from None

    monkeypatch.setattr(joblib, "Parallel", Racing)
    with pytest.raises(KeyboardInterrupt):
        list(_pool.map_unordered(abs, [1, 2], jobs=2))
