"""The CLI in a subprocess: stdin, bad scheduler addresses."""

from __future__ import annotations

import csv
import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sgreward import (
    SensorInputError,
    dump_config,
    paper_config,
)

NAMES = ("vibration", "temperature", "collision")


def _rows(n: int, seed: int = 3) -> list[list[str]]:
    rng = np.random.default_rng(seed)
    return [
        [f"{0.02 * i:.2f}", "ok", f"{rng.uniform(1, 9):.3f}", f"{rng.uniform(20, 70):.3f}", "0"]
        for i in range(n)
    ]


def _write(path: Path, rows: list[list[str]], raw: dict[int, str] | None = None) -> Path:
    """A log of ``rows``; ``raw[i]`` replaces data row ``i`` by a literal line."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["time", "note", *NAMES])
    for i, row in enumerate(rows):
        if raw and i in raw:
            buf.write(raw[i] + "\n")
        else:
            w.writerow(row)
    path.write_text(buf.getvalue(), encoding="utf-8")
    return path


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
    from sgreward import _io

    stream = _io._BoundedReader(io.BytesIO(b"x" * 100), 50, "<stdin>")
    with pytest.raises(SensorInputError, match="more than 50 bytes on standard input"):
        stream.read()


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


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


TINY_VARY = """
[sweep]
seeds = 2
methods = ["Manual2", "PropSGR"]

[settings]
trials = {trials}
probes = 3

[vary]
gamma_e = {values}
"""


def _write_sweep(
    tmp_path: Path, trials: int = 40, values: str = "[0.01, 0.02]", name: str = "t"
) -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(TINY_VARY.format(trials=trials, values=values))
    return path
