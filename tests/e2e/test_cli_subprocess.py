"""The CLI in a subprocess: stdin, bad scheduler addresses."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

import pytest

from _support.cli_files import log_rows as _rows
from _support.cli_files import one_line as _one_line
from _support.cli_files import write_log as _write
from _support.cli_files import write_sweep as _write_sweep
from sgreward import (
    SensorInputError,
    dump_config,
    paper_config,
)


@pytest.fixture
def config_file(tmp_path: Path) -> Path:
    path = tmp_path / "paper.toml"
    path.write_text(dump_config(paper_config()), encoding="utf-8")
    return path


def test_stdin_is_read_and_bounded(tmp_path, config_file):
    """Old code: '-' was taken as a file name ("No such file or directory")."""
    rows = _rows(25)
    log = _write(tmp_path / "log.csv", rows)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "sgreward", "evaluate", "-", "--config", str(config_file)]
    cmd += ["--inputs-per-action", "5", "--no-plot", "--out", str(out)]
    with log.open("rb") as fh:
        done = subprocess.run(cmd, stdin=fh, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "evaluated 5 actions from 25 rows" in done.stdout
    # the bound: more bytes than allowed on stdin is one line naming <stdin>
    from sgreward.replay import _source

    stream = _source._BoundedReader(io.BytesIO(b"x" * 100), 50, "<stdin>")
    with pytest.raises(SensorInputError, match="more than 50 bytes on standard input"):
        stream.read()


def test_a_scheduler_that_is_not_an_address_is_one_line_and_no_debris(tmp_path):
    """Old code: a 52-line traceback; sweep.json and tasks/ were left behind."""
    pytest.importorskip("dask.distributed")
    sweep = _write_sweep(tmp_path)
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
