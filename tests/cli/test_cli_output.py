"""The CLI's output folders: written whole or not at all, progress on stderr, a full disk named."""

from __future__ import annotations

import contextlib
import errno
import os
import re
from pathlib import Path

import pytest

import sgreward
import sgreward.envs
from _support import ROOT
from _support.cli_files import one_line as _one_line
from _support.cli_files import write_sweep as _write
from sgreward import (
    ConfigError,
)
from sgreward._io import output_folder
from sgreward.cli import main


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


def test_disk_full_exits_2_and_leaves_no_temporary_file(tmp_path, capsys, monkeypatch):
    from sgreward import _io

    original = _io.TempFiles.new
    calls = []

    def full(self, name):  # the third file finds the disk full
        calls.append(name)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.out / name))
        return original(self, name)

    monkeypatch.setattr(_io.TempFiles, "new", full)
    out = tmp_path / "out"
    status = main(
        ["reproduce", "--trials", "2", "--seeds", "1", "--methods", "Manual1", "--jobs", "1",
         "--out", str(out), "--no-progress"]
    )  # fmt: skip
    assert status == 2
    assert "No space left on device" in capsys.readouterr().err
    assert not out.exists() or list(out.iterdir()) == []


CONFIG = sgreward.paper_config()


# ---------------------------------------------------------------------- 7. exit 2, no traceback
@pytest.fixture
def config_toml(tmp_path: Path) -> Path:
    path = tmp_path / "robot.toml"
    path.write_text(sgreward.dump_config(CONFIG))
    return path


def test_an_early_error_leaves_no_output_folder(tmp_path, config_toml, capsys):
    log = tmp_path / "log.csv"
    log.write_text("vibration,temperature\n1,2\n")  # no collision column
    out = tmp_path / "deep" / "out"
    status = main(
        ["evaluate", str(log), "--config", str(config_toml), "--inputs-per-action", "1",
         "--out", str(out)]
    )  # fmt: skip
    assert status == 2
    assert "column 'collision': missing" in capsys.readouterr().err
    assert not (tmp_path / "deep").exists()


def test_a_failed_run_leaves_no_lock_and_no_folder(tmp_path):
    out = tmp_path / "new" / "out"
    with pytest.raises(ConfigError), output_folder(out):
        raise ConfigError("boom")
    assert not (tmp_path / "new").exists()


# ------------------------------------------------------------------ disk full
def test_a_full_disk_names_the_result_file(tmp_path):
    """Old code: 'No space left on device' without the file's name (a real ENOSPC here)."""
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full")
    from sgreward._io import _NamedWriter

    fh = _NamedWriter(os.open("/dev/full", os.O_WRONLY), tmp_path / "results.csv")
    with pytest.raises(OSError, match=r"cannot write .*results\.csv: No space left") as info:
        fh.write("x" * 100_000)  # larger than the buffer: written at once
    assert info.value.errno == errno.ENOSPC
    assert "disk or the quota is full" in str(info.value)
    with contextlib.suppress(OSError):
        fh.close()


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
