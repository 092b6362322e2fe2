"""Opening a log (devices, FIFOs, directories refused at once)."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest

from sgreward import (
    SensorInputError,
    dump_config,
    paper_config,
)
from sgreward.cli import main
from sgreward.replay._source import open_log
from sgreward.replay.log import read_header


# ------------------------------------------------------------------ regular files only
def test_a_device_is_refused_at_once():
    """Old code: /dev/zero was read forever."""
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    with pytest.raises(SensorInputError, match=r"not a regular file \(a character device"):
        open_log("/dev/zero")
    with pytest.raises(SensorInputError, match="not a regular file"):
        read_header("/dev/zero")


def test_a_fifo_is_refused_at_once_without_a_writer(tmp_path):
    """Old code: opening a FIFO blocked until a writer came (forever)."""
    if not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs")
    fifo = tmp_path / "log.csv"
    os.mkfifo(fifo)
    result: list[BaseException] = []

    def attempt() -> None:
        try:
            open_log(fifo)
        except BaseException as exc:
            result.append(exc)

    thread = threading.Thread(target=attempt, daemon=True)
    thread.start()
    thread.join(60)  # a deadline, not a timing assertion: a blocked open never returns
    assert not thread.is_alive(), "opening the FIFO blocked"
    assert len(result) == 1
    assert isinstance(result[0], SensorInputError)
    assert "FIFO" in str(result[0])


def test_a_directory_is_refused(tmp_path):
    with pytest.raises(SensorInputError, match="a directory"):
        open_log(tmp_path)


@pytest.fixture
def config_file(tmp_path: Path) -> Path:
    path = tmp_path / "paper.toml"
    path.write_text(dump_config(paper_config()), encoding="utf-8")
    return path


def test_the_cli_refuses_dev_zero_in_one_line(tmp_path, config_file, capsys):
    """Old code: `sgreward evaluate /dev/zero` never ended."""
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    out = tmp_path / "out"
    argv = ["evaluate", "/dev/zero", "--config", str(config_file), "--inputs-per-action", "5"]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    assert "/dev/zero: not a regular file" in err
    assert not out.exists()
