"""Sweeps and command lines (issue 24, part B): task files, caps, orphans, locks, messages.

Every test here failed on the code before issue 24's part B (see each docstring).
"""

from __future__ import annotations

import errno
import json
import os
import pickle
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from sgreward.cli import main
from sgreward.errors import ConfigError
from sgreward.sweep import load_sweep, run_sweep, sweep_from_dict, write_sweep
from sgreward.sweep.run import _task_for
from sgreward.sweep.taskfile import TaskFileError, decode_task, encode_task, read_task_file

TINY = """
[sweep]
seeds = 2
methods = ["Manual2", "PropSGR"]

[settings]
trials = {trials}
probes = 3

[vary]
gamma_e = {values}
"""


def _write(tmp_path: Path, trials: int = 40, values: str = "[0.01, 0.02]", name: str = "t") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(TINY.format(trials=trials, values=values))
    return path


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, bytes]:
    """A finished tiny sweep: (sweep file, folder, results.csv)."""
    tmp = tmp_path_factory.mktemp("finished")
    sweep = _write(tmp)
    out = tmp / "out"
    write_sweep(run_sweep(load_sweep(sweep), out, jobs=1, progress=False), out, plots=False)
    return sweep, out, (out / "results.csv").read_bytes()


def _copy(src: Path, dst: Path) -> Path:
    (dst / "tasks").mkdir(parents=True)
    for p in (src / "tasks").iterdir():
        (dst / "tasks" / p.name).write_bytes(p.read_bytes())
    (dst / "sweep.json").write_bytes((src / "sweep.json").read_bytes())
    return dst


# ------------------------------------------------------------------ task files
class _Planted:
    def __reduce__(self) -> tuple[object, tuple[str]]:
        return (os.system, (f"touch {os.environ.get('SGR_PLANT_MARK', '/nonexistent/x')}",))


def test_a_planted_pickle_is_never_executed(tmp_path, finished, monkeypatch):
    """Old code: a planted tasks/<key>.pkl ran its code on the next sweep."""
    sweep, src, expected = finished
    out = _copy(src, tmp_path / "out")
    mark = tmp_path / "executed"
    monkeypatch.setenv("SGR_PLANT_MARK", str(mark))
    spec = load_sweep(sweep)
    for path in (out / "tasks").glob("*.json"):
        (out / "tasks" / f"{path.stem}.pkl").write_bytes(pickle.dumps(_Planted()))
        path.unlink()
    result = run_sweep(spec, out, jobs=1, progress=False)
    write_sweep(result, out, plots=False)
    assert not mark.exists()
    assert result.ran == result.total == 4
    assert (out / "results.csv").read_bytes() == expected


def test_bit_flips_in_a_task_file_never_change_a_result(finished):
    """Old code: of 40 flips, 5 changed results.csv silently and 10 gave tracebacks."""
    sweep, out, _ = finished
    spec = load_sweep(sweep)
    task = _task_for(spec.cells[0], spec.seeds[0])
    path = out / "tasks" / f"{task.key}.json"
    good = path.read_bytes()
    original = decode_task(good, task)
    rng = np.random.default_rng(24)
    outcomes = {"refused": 0, "same": 0}
    messages: list[str] = []
    for _ in range(300):
        data = bytearray(good)
        i = int(rng.integers(len(data)))
        data[i] ^= 1 << int(rng.integers(8))
        try:
            runs = decode_task(bytes(data), task, "flipped.json")
        except TaskFileError as exc:
            messages.append(str(exc))
            outcomes["refused"] += 1
            continue
        # a flip JSON reads the same way (say 1e-05 -> 1E-05) may pass: it changes nothing
        assert encode_task(task.key, runs) == encode_task(task.key, original)
        outcomes["same"] += 1
    assert outcomes["refused"] >= 250, outcomes
    assert all(m.startswith("flipped.json: ") and "\n" not in m for m in messages)


@pytest.mark.parametrize(
    "damage",
    ["flip", "truncate", "other_task", "fifo", "symlink", "empty", "deep", "huge_shape"],
)
def test_a_damaged_task_file_is_run_again_and_counted(tmp_path, finished, damage, capsys):
    """Old code: tracebacks (or silent changes) instead of a rerun."""
    sweep, src, expected = finished
    out = _copy(src, tmp_path / "out")
    spec = load_sweep(sweep)
    task = _task_for(spec.cells[1], spec.seeds[1])
    victim = out / "tasks" / f"{task.key}.json"
    good = victim.read_bytes()
    other = next(p for p in (out / "tasks").glob("*.json") if p != victim)
    victim.unlink()
    if damage == "flip":
        data = bytearray(good)
        data[len(data) // 2] ^= 0x04
        victim.write_bytes(bytes(data))
    elif damage == "truncate":
        victim.write_bytes(good[: len(good) // 3])
    elif damage == "other_task":
        victim.write_bytes(other.read_bytes())
    elif damage == "fifo":
        os.mkfifo(victim)
    elif damage == "symlink":
        victim.symlink_to(other)
    elif damage == "empty":
        victim.write_bytes(b"")
    elif damage == "deep":
        victim.write_bytes(b"[" * 100_000 + b"]" * 100_000)
    else:
        doc = json.loads(good)
        doc["runs"][0]["actions"]["shape"] = [10**30]
        victim.write_bytes(json.dumps(doc).encode())
    with pytest.raises(TaskFileError):
        read_task_file(victim, task)
    argv = ["sweep", str(sweep), "--out", str(out), "--jobs", "1", "--no-progress", "--no-plots"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "ran 1 of 4 tasks (3 were done); 1 task files failed their check" in printed
    assert json.loads((out / "sweep.json").read_text())["rejected_task_files"] == 1
    assert (out / "results.csv").read_bytes() == expected
    assert victim.read_bytes() == good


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


def test_reproduce_seeds_are_bounded_in_one_line(tmp_path, capsys):
    """Old code: --seeds 1000000000 allocated 3 GB in 11 s."""
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as info:
        main(["reproduce", "--seeds", "1000000000", "--out", str(out)])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2, err
    assert "--seeds: must be in [1, 1000]" in err[0]
    assert "use a sweep for more" in err[0]
    assert "--help" in err[1]
    assert not out.exists()
    for bad in (["--trials", "0"], ["--jobs", "0"], ["--trials", "10000000"]):
        with pytest.raises(SystemExit):
            main(["reproduce", *bad, "--out", str(out)])
        assert len(capsys.readouterr().err.strip().splitlines()) == 2


# ------------------------------------------------------------------ messages
@pytest.mark.parametrize(
    "argv",
    [["BAD"], ["sweep"], ["reproduce", "--jobs", "x"], ["evaluate", "x.csv"], ["--nope"]],
)
def test_argument_errors_are_two_lines(argv, capsys):
    """Old code: 6-8 lines of usage before the error."""
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2, err
    assert ": error: " in err[0]
    assert err[1].endswith("--help')")


def test_a_scheduler_that_is_not_an_address_is_one_line_and_no_debris(tmp_path):
    """Old code: a 52-line traceback; sweep.json and tasks/ were left behind."""
    pytest.importorskip("dask.distributed")
    sweep = _write(tmp_path)
    out = tmp_path / "out"
    done = subprocess.run(
        [sys.executable, "-m", "sgreward", "sweep", str(sweep), "--out", str(out),
         "--scheduler", "not a url", "--no-progress"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 2
    line = _one_line(done.stderr)
    assert "--scheduler 'not a url': not a scheduler address" in line
    assert not out.exists()


def test_an_unreachable_scheduler_is_one_line_and_no_debris(tmp_path, monkeypatch, capsys):
    """Old code: a traceback after 30 s; sweep.json and tasks/ were left behind."""
    pytest.importorskip("dask.distributed")
    import sgreward.sweep.run as run_module

    monkeypatch.setattr(run_module, "SCHEDULER_TIMEOUT", 2.0)
    sweep = _write(tmp_path)
    out = tmp_path / "out"
    argv = ["sweep", str(sweep), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9"]
    assert main([*argv, "--no-progress"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "--scheduler tcp://127.0.0.1:9: cannot connect within 2 s" in line
    assert not out.exists()
    # a folder that existed keeps what it had and gains nothing
    out.mkdir()
    assert main([*argv, "--no-progress"]) == 2
    assert list(out.iterdir()) == []


def test_a_full_disk_is_one_line_naming_the_file_and_leaves_no_debris(
    tmp_path, monkeypatch, capsys
):
    """Old code: 'No space left on device' with no file named; tasks/ left behind."""
    from sgreward import _io

    def full(_fh: object, _data: bytes) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(_io, "_write_all", full)
    sweep = _write(tmp_path)
    out = tmp_path / "out"
    argv = ["sweep", str(sweep), "--out", str(out), "--jobs", "1", "--no-progress"]
    assert main(argv) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"cannot write {out / 'sweep.json'}: No space left on device" in line
    assert not out.exists()


# ------------------------------------------------------------------ locks
def test_two_sweeps_on_one_out_never_both_succeed(tmp_path):
    """Old code: 3 of 12 times both exited 0 and the first's results were gone."""
    first = _write(tmp_path, trials=60, values="[0.01, 0.02]", name="first")
    second = _write(tmp_path, trials=60, values="[0.03, 0.04]", name="second")
    out = tmp_path / "out"
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "sgreward",
                "sweep",
                str(f),
                "--out",
                str(out),
                "--jobs",
                "1",
                "--no-progress",
                "--no-plots",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for f in (first, second)
    ]
    results = [p.communicate(timeout=600) for p in procs]
    codes = [p.returncode for p in procs]
    assert sorted(codes) == [0, 2], results
    winner = (first, second)[codes.index(0)]
    loser_err = results[codes.index(2)][1]
    line = _one_line(loser_err)
    assert "in use by another run" in line or "different sweep" in line
    assert (out / "sweep.toml").read_bytes() == winner.read_bytes()
    rows = (out / "results.csv").read_text().splitlines()
    gammas = {r.split(",")[2] for r in rows[1:]}
    assert gammas == ({"0.01", "0.02"} if winner == first else {"0.03", "0.04"})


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
    sweep = _write(tmp_path, trials=1000, values="[0.005, 0.01, 0.02, 0.04]")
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
