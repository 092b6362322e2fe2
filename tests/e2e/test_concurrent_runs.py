"""Two runs on one output folder: one is refused at once, never both write."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from _support.cli_files import log_rows as _rows
from _support.cli_files import one_line as _one_line
from _support.cli_files import write_log as _write
from _support.cli_files import write_sweep as _write_sweep
from sgreward import (
    dump_config,
    paper_config,
)
from sgreward._io import LOCK_NAME, folder_lock, output_folder
from sgreward.cli import main
from sgreward.sweep.search import load_search, run_search

optuna = pytest.importorskip("optuna")
from _support.studies import TOY  # noqa: E402  (after the skip)
from _support.studies import refused_in_one_line as _refused  # noqa: E402
from _support.studies import write_file as _file  # noqa: E402

optuna.logging.set_verbosity(optuna.logging.WARNING)


# ------------------------------------------------------------------ 7: the folder's lock
def test_a_second_search_on_a_folder_in_use_is_refused_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    holder = textwrap.dedent(
        f"""
        import sys
        from pathlib import Path
        from sgreward._io import folder_lock
        with folder_lock(Path({str(out)!r})):
            print("held", flush=True)
            sys.stdin.read()
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", holder], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "held"
        spec = load_search(_file(tmp_path, "toy.toml", TOY))
        text = _refused(lambda: run_search(spec, out, jobs=1, progress=False))
        assert "in use by another run" in text
        assert not (out / "study.sqlite3").exists()  # refused before the study was touched
        argv = ["search", str(tmp_path / "toy.toml"), "--out", str(out), "--jobs", "1"]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "in use by another run" in err
        assert err.count("\n") == 1
    finally:
        proc.communicate("", timeout=60)


# ------------------------------------------------------------------ locks
def test_an_out_folder_in_use_is_refused_at_once(tmp_path):
    """Old code: nothing stopped a second run on the same folder."""
    out = tmp_path / "out"
    with output_folder(out):
        assert (out / LOCK_NAME).exists()
        holder = subprocess.run(
            [sys.executable, "-c",
             "import sys; from pathlib import Path; from sgreward._io import output_folder\n"
             "from sgreward.errors import ConfigError\n"
             "try:\n    with output_folder(Path(sys.argv[1])): pass\n"
             "except ConfigError as e:\n    print(e); sys.exit(3)\n",
             str(out)],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert holder.returncode == 3, holder.stderr
        assert "in use by another run" in holder.stdout
        assert f"process {os.getpid()}" in holder.stdout
        with output_folder(out):  # the same process may nest
            pass
    assert not (out / LOCK_NAME).exists()  # released and removed
    with output_folder(out):  # free again
        pass


@pytest.fixture
def config_file(tmp_path: Path) -> Path:
    path = tmp_path / "paper.toml"
    path.write_text(dump_config(paper_config()), encoding="utf-8")
    return path


def test_two_evaluates_on_one_out_do_not_both_write(tmp_path, config_file):
    """Old code: both runs wrote into one folder."""
    log = _write(tmp_path / "log.csv", _rows(50))
    out = tmp_path / "out"
    argv = ["evaluate", str(log), "--config", str(config_file), "--inputs-per-action", "5"]
    with output_folder(out):
        assert main([*argv, "--out", str(out), "--no-plot"]) == 0  # the same process nests
    with folder_lock(out):
        child = subprocess.run(
            [sys.executable, "-m", "sgreward", *argv, "--out", str(out), "--no-plot"],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
    assert child.returncode == 2
    assert child.stderr.count("\n") == 1, child.stderr
    assert "in use by another run" in child.stderr


# ------------------------------------------------------------------ locks
def test_two_sweeps_on_one_out_never_both_succeed(tmp_path):
    """Old code: 3 of 12 times both exited 0 and the first's results were gone."""
    first = _write_sweep(tmp_path, trials=60, values="[0.01, 0.02]", name="first")
    second = _write_sweep(tmp_path, trials=60, values="[0.03, 0.04]", name="second")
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
