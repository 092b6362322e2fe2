"""Logs and output folders (issue 24, part B): exact lines, bounded skips, regular files.

Every test here failed on the code before issue 24's part B (see each docstring).
"""

from __future__ import annotations

import contextlib
import csv
import errno
import io
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from sgreward import RewardGenerator, SensorInputError, dump_config, paper_config
from sgreward._io import LOCK_NAME, folder_lock, log_header, open_log, output_folder
from sgreward.cli import main
from sgreward.errors import ConfigError
from sgreward.replay import evaluate_log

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


def _generator() -> RewardGenerator:
    return RewardGenerator.from_config(paper_config())


def _replay(path: Path, skip_bad: bool, per: int = 10):
    replay = evaluate_log(path, _generator(), inputs_per_action=per, skip_bad=skip_bad)
    return replay, list(replay)


@pytest.fixture
def config_file(tmp_path: Path) -> Path:
    path = tmp_path / "paper.toml"
    path.write_text(dump_config(paper_config()), encoding="utf-8")
    return path


# ------------------------------------------------------------------ line numbers
def test_an_unterminated_quote_is_named_at_its_own_line(tmp_path):
    """Old code: the error named line 302 (the end of the file), not line 52."""
    rows = _rows(301)
    # data row 50 is physical line 52 (header line 1, rows from line 2)
    log = _write(tmp_path / "log.csv", rows, {50: '1.00,"open quote,5.0,30.0,0'})
    with pytest.raises(SensorInputError) as info:
        _replay(log, skip_bad=False)
    assert str(info.value).startswith(f"{log}:52: "), str(info.value)


def test_skip_bad_skips_only_the_line_of_an_unterminated_quote(tmp_path):
    """Old code: lines 53-302 were dropped with one row reported skipped."""
    rows = _rows(301)
    log = _write(tmp_path / "log.csv", rows, {50: '1.00,"open quote,5.0,30.0,0'})
    replay, actions = _replay(log, skip_bad=True)
    assert replay.skipped == 1
    assert replay.rows == 301
    assert sum(a.n_inputs for a in actions) == 300
    assert actions[-1].last_line == 302
    # the same numbers as the log without the bad line
    clean = _write(tmp_path / "clean.csv", rows[:50] + rows[51:])
    _, expected = _replay(clean, skip_bad=False)
    assert [a.reward for a in actions] == [a.reward for a in expected]


def test_a_quote_in_an_ignored_last_column_does_not_swallow_the_file(tmp_path):
    """Old code: the rest of the file became one ignored field; the row was accepted."""
    rows = _rows(100)
    for row in rows:  # put the note last, so that its quote runs to the end of the file
        row.append(row.pop(1))
    text = io.StringIO()
    w = csv.writer(text, lineterminator="\n")
    w.writerow(["time", *NAMES, "note"])
    for i, row in enumerate(rows):
        if i == 10:
            text.write(",".join(row[:-1]) + ',"never closed\n')
        else:
            w.writerow(row)
    log = tmp_path / "log.csv"
    log.write_text(text.getvalue())
    replay, actions = _replay(log, skip_bad=True)
    assert replay.skipped == 1
    assert sum(a.n_inputs for a in actions) == 99
    assert "log.csv:12:" in replay.skipped_examples[0]


def test_quoted_newlines_give_the_records_first_line(tmp_path):
    """Old code: a record spanning lines 5-7 was reported at line 7, its last line."""
    rows = _rows(20)
    rows[3][1] = "two\nlines\nof note"  # data row 3 starts at line 5 and spans 5-7
    rows[8][2] = "x"  # a bad cell at data row 8: line 5 + 3 + 4 = 12
    log = _write(tmp_path / "log.csv", rows)
    with pytest.raises(SensorInputError, match=r"log\.csv:12: column 'vibration'"):
        _replay(log, skip_bad=False)
    rows[8][2] = "5.0"
    log = _write(tmp_path / "log.csv", rows)
    replay, actions = _replay(log, skip_bad=False, per=4)
    assert replay.rows == 20
    assert actions[0].last_line == 5  # the multi-line row starts at line 5
    assert actions[1].first_line == 8


def test_a_bad_record_spanning_lines_costs_only_its_first_line(tmp_path):
    """Old code: a stray quote paired with a later one and the lines between were dropped.

    (Had the record the two quotes make been a valid row, it would be one: CSV allows a
    quoted field to hold newlines.)
    """
    rows = _rows(40)
    raw = {5: '0.10,"stray,5.0,30.0,0', 15: 'late",5.0'}
    log = _write(tmp_path / "log.csv", rows, raw)
    replay, actions = _replay(log, skip_bad=True)
    assert replay.skipped == 2  # the two lines, each on its own
    assert sum(a.n_inputs for a in actions) == 38
    assert any(":7:" in m for m in replay.skipped_examples)


def test_a_line_longer_than_the_bound_is_one_bad_record(tmp_path, monkeypatch):
    """Old code: csv's field limit error ended the row at the wrong line (or read it whole)."""
    import sgreward.replay.log as log_module

    monkeypatch.setattr(log_module, "MAX_LINE_CHARS", 1000)
    rows = _rows(30)
    log = _write(tmp_path / "log.csv", rows, {4: "1," * 3000})
    replay, actions = _replay(log, skip_bad=True)
    assert replay.skipped == 1
    assert sum(a.n_inputs for a in actions) == 29
    assert "log.csv:6:" in replay.skipped_examples[0]
    assert "longer than 1000" in replay.skipped_examples[0]


# ------------------------------------------------------------------ regular files only
def test_a_device_is_refused_at_once():
    """Old code: /dev/zero was read forever."""
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    with pytest.raises(SensorInputError, match=r"not a regular file \(a character device"):
        open_log("/dev/zero")
    with pytest.raises(SensorInputError, match="not a regular file"):
        log_header("/dev/zero")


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


def test_a_failed_run_leaves_no_lock_and_no_folder(tmp_path):
    out = tmp_path / "new" / "out"
    with pytest.raises(ConfigError), output_folder(out):
        raise ConfigError("boom")
    assert not (tmp_path / "new").exists()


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


def test_a_full_disk_in_write_atomic_names_the_file(tmp_path, monkeypatch):
    from sgreward import _io

    def full(_fh: object, _data: bytes) -> None:
        raise OSError(errno.EDQUOT, os.strerror(errno.EDQUOT))

    monkeypatch.setattr(_io, "_write_all", full)
    with pytest.raises(OSError, match=r"cannot write .*sweep\.json: .*quota") as info:
        _io.write_atomic(tmp_path / "sweep.json", b"{}")
    assert info.value.strerror.count("\n") == 0
    assert list(tmp_path.iterdir()) == []  # the temporary file was removed
