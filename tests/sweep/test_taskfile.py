"""Sweeps and command lines (issue 24, part B): task files, caps, orphans, locks, messages.

Every test here failed on the code before issue 24's part B (see each docstring).
"""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path

import numpy as np
import pytest

from _support.cli_files import write_sweep as _write
from sgreward.cli import main
from sgreward.sweep import load_sweep, run_sweep, write_sweep
from sgreward.sweep._taskfile import TaskFileError, decode_task, encode_task, read_task_file
from sgreward.sweep.run import _task_for


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, bytes]:
    """A finished tiny sweep: (sweep file, folder, results.csv)."""
    tmp = tmp_path_factory.mktemp("finished")
    sweep = _write(tmp, trials=5)  # the task files' handling, not learning, is tested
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
