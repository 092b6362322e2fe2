"""Sensor-log replay: evaluate_log and the ``sgreward evaluate`` command."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest

import sgreward
import sgreward.envs
from _support import random_blocks
from sgreward import (
    ConfigError,
    RewardGenerator,
    SensorInputError,
    dump_config,
    paper_config,
)
from sgreward.cli import main
from sgreward.replay import LogReplay, evaluate_log
from sgreward.replay.report import _Downsampler

NAMES = ("vibration", "temperature", "collision")


def write_log(
    path: Path,
    blocks: list[np.ndarray],
    extra: bool = True,
    labels: bool = False,
) -> Path:
    """A log with the paper's three sensors, plus time, note and action columns."""
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", "note", *NAMES, *(["action"] if labels else [])])
        t = 0
        for k, block in enumerate(blocks):
            for row in block:
                tail = [f"a{k}"] if labels else []
                w.writerow(
                    [f"{0.02 * t:.2f}", "x" if extra else "", *(repr(float(v)) for v in row), *tail]
                )
                t += 1
    return path


@pytest.fixture
def blocks() -> list[np.ndarray]:
    return random_blocks(np.random.default_rng(5), 12, n_inputs=40)


@pytest.fixture
def config_file(tmp_path: Path) -> Path:
    path = tmp_path / "paper.toml"
    path.write_text(dump_config(paper_config()), encoding="utf-8")
    return path


def generator() -> RewardGenerator:
    return RewardGenerator.from_config(paper_config())


def test_evaluate_log_equals_generator_on_same_blocks(
    tmp_path: Path, blocks: list[np.ndarray]
) -> None:
    log = write_log(tmp_path / "log.csv", blocks)
    replay = evaluate_log(log, generator(), inputs_per_action=40, time_column="time")
    assert isinstance(replay, LogReplay)
    records = list(replay)
    reference = generator()
    assert len(records) == len(blocks)
    for k, (rec, block) in enumerate(zip(records, blocks, strict=True)):
        expected = reference.evaluate_action(block)
        assert rec.index == k
        assert (rec.first_line, rec.last_line) == (2 + 40 * k, 41 + 40 * k)
        assert rec.n_inputs == 40
        assert rec.reward == expected.reward
        np.testing.assert_array_equal(rec.result.evaluations, expected.evaluations)
        np.testing.assert_array_equal(rec.result.active, expected.active)
        assert rec.t_start == pytest.approx(0.02 * 40 * k)
    assert replay.rows == 40 * len(blocks)
    assert replay.skipped == 0
    assert any(r.reward < 0 for r in records)


def test_action_column_groups_runs_and_long_actions_stream(
    tmp_path: Path, blocks: list[np.ndarray]
) -> None:
    uneven = [b[: 10 + 5 * k] for k, b in enumerate(blocks[:6])]
    log = write_log(tmp_path / "log.csv", uneven, labels=True)
    reference = generator()
    expected = [reference.evaluate_action(b) for b in uneven]
    # chunk_rows=7: every action longer than 7 rows switches to the streaming API.
    for chunk in (10_000, 7):
        replay = LogReplay(log, generator(), action_column="action", chunk_rows=chunk)
        records = list(replay)
        assert [r.label for r in records] == [f"a{k}" for k in range(6)]
        assert [r.n_inputs for r in records] == [len(b) for b in uneven]
        for rec, exp in zip(records, expected, strict=True):
            assert rec.reward == pytest.approx(exp.reward, abs=1e-12)
            np.testing.assert_allclose(rec.result.evaluations, exp.evaluations, atol=1e-12)


def test_last_partial_action_and_blank_lines(tmp_path: Path, blocks: list[np.ndarray]) -> None:
    log = write_log(tmp_path / "log.csv", blocks[:2])
    log.write_text(log.read_text() + "\n\n", encoding="utf-8")
    records = list(evaluate_log(log, generator(), inputs_per_action=30))
    assert [r.n_inputs for r in records] == [30, 30, 20]


def bad_log(tmp_path: Path, blocks: list[np.ndarray], line: int, new: str) -> Path:
    log = write_log(tmp_path / "log.csv", blocks[:3])
    lines = log.read_text().splitlines()
    lines[line - 1] = new
    log.write_text("\n".join(lines) + "\n")
    return log


@pytest.mark.parametrize(
    ("new", "message"),
    [
        ("0.5,x,abc,20.0,0.0", "column 'vibration': 'abc' is not a number"),
        ("0.5,x,2.0,,0.0", "column 'temperature': empty cell"),
        ("0.5,x,2.0,20.0,nan", "column 'collision': 'nan' is not a finite number"),
        ("0.5,x,2.0,20.0", "column 'collision': missing (ragged row: 4 fields, the header has 5)"),
        ("0.5,x,2.0,20.0,0.0,9", "ragged row: 6 fields, the header has 5"),
    ],
)
def test_bad_rows_fail_with_line_and_column(
    tmp_path: Path, blocks: list[np.ndarray], new: str, message: str
) -> None:
    log = bad_log(tmp_path, blocks, 57, new)
    with pytest.raises(SensorInputError) as err:
        list(evaluate_log(log, generator(), inputs_per_action=40))
    assert str(err.value).startswith(f"{log}:57: {message}")
    # skip_bad: the row is skipped and counted; the action around it has one input less.
    replay = evaluate_log(log, generator(), inputs_per_action=40, skip_bad=True)
    records = list(replay)
    assert replay.skipped == 1
    assert replay.skipped_examples == [str(err.value).split(" (pass --skip-bad")[0]]
    assert [r.n_inputs for r in records] == [40, 40, 39]
    assert records[1].last_line == 82  # the second action reached one row further


def test_bad_time_and_label_cells(tmp_path: Path, blocks: list[np.ndarray]) -> None:
    log = bad_log(tmp_path, blocks, 5, "soon,x,2.0,20.0,0.0")
    with pytest.raises(SensorInputError, match=r":5: column 'time': 'soon' is not a number"):
        list(evaluate_log(log, generator(), inputs_per_action=40, time_column="time"))
    list(evaluate_log(log, generator(), inputs_per_action=40))  # time not used: fine


def test_header_problems(tmp_path: Path) -> None:
    log = tmp_path / "log.csv"
    log.write_text("time,vibration,collision\n0,1,0\n")
    with pytest.raises(SensorInputError, match=r"log.csv:1: column 'temperature': missing"):
        list(evaluate_log(log, generator(), inputs_per_action=10))
    log.write_text("vibration,temperature,collision,vibration\n1,2,0,1\n")
    with pytest.raises(SensorInputError, match=r":1: column 'vibration': appears 2 times"):
        list(evaluate_log(log, generator(), inputs_per_action=10))
    log.write_text("vibration,temperature,collision\n1,2,0\n")
    with pytest.raises(SensorInputError, match=r":1: column 'step': missing"):
        list(evaluate_log(log, generator(), action_column="step"))
    log.write_text("")
    with pytest.raises(SensorInputError, match="the file is empty"):
        list(evaluate_log(log, generator(), inputs_per_action=10))
    with pytest.raises(SensorInputError, match="cannot read the log"):
        list(evaluate_log(tmp_path / "nope.csv", generator(), inputs_per_action=10))


def test_argument_checks(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="exactly one of"):
        evaluate_log(tmp_path / "x.csv", generator())
    with pytest.raises(ConfigError, match="exactly one of"):
        evaluate_log(tmp_path / "x.csv", generator(), inputs_per_action=3, action_column="a")
    with pytest.raises(ConfigError, match="integer >= 1"):
        evaluate_log(tmp_path / "x.csv", generator(), inputs_per_action=0)


def test_cli_writes_results(
    tmp_path: Path, blocks: list[np.ndarray], config_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = write_log(tmp_path / "log.csv", blocks)
    out = tmp_path / "out"
    argv = ["evaluate", str(log), "--config", str(config_file), "--inputs-per-action", "40"]
    assert main([*argv, "--out", str(out), "--time-column", "time"]) == 0
    assert "evaluated 12 actions from 480 rows (0 skipped)" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == [
        "actions.csv",
        "config.toml",
        "evaluations.png",
        "summary.json",
    ]
    with (out / "actions.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == [
        "index", "first_line", "last_line", "n_inputs", "t_start", "t_end", "reward",
        *(f"M_E_{n}" for n in NAMES), *(f"active_{n}" for n in NAMES), "warming_up", "alarm",
    ]  # fmt: skip
    reference = generator()
    for row, block in zip(rows, blocks, strict=True):
        exp = reference.evaluate_action(block)
        assert float(row["reward"]) == exp.reward  # repr round-trips exactly
        assert [float(row[f"M_E_{n}"]) for n in NAMES] == exp.evaluations.tolist()
        assert [row[f"active_{n}"] == "1" for n in NAMES] == exp.active.tolist()
    assert (out / "evaluations.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sgreward_config(out / "config.toml") == paper_config()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["rows"] == 480
    assert summary["actions"] == 12
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    assert oct((out / "actions.csv").stat().st_mode & 0o777) != oct(0o600)


def sgreward_config(path: Path) -> object:
    from sgreward import load_config

    return load_config(path).replace(source=None)


def test_cli_action_column_and_no_plot(
    tmp_path: Path, blocks: list[np.ndarray], config_file: Path
) -> None:
    log = write_log(tmp_path / "log.csv", blocks[:4], labels=True)
    out = tmp_path / "o"
    argv = ["evaluate", str(log), "--config", str(config_file), "--action-column", "action"]
    assert main([*argv, "--out", str(out), "--no-plot"]) == 0
    assert not (out / "evaluations.png").exists()
    with (out / "actions.csv").open() as f:
        assert [r["action"] for r in csv.DictReader(f)] == ["a0", "a1", "a2", "a3"]


def test_cli_bad_row_fails_atomically(
    tmp_path: Path, blocks: list[np.ndarray], config_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = bad_log(tmp_path, blocks, 100, "0.5,x,2.0,hot,0.0")
    out = tmp_path / "out"
    out.mkdir()
    (out / "actions.csv").write_text("old results\n")
    argv = ["evaluate", str(log), "--config", str(config_file), "--inputs-per-action", "40"]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert (
        f"sgreward evaluate: error: {log}:100: column 'temperature': 'hot' is not a number" in err
    )
    assert "--skip-bad" in err
    # Nothing partial: the old file is untouched and no temporary file is left.
    assert (out / "actions.csv").read_text() == "old results\n"
    assert sorted(p.name for p in out.iterdir()) == ["actions.csv"]


def test_cli_skip_bad_counts_and_reports(
    tmp_path: Path, blocks: list[np.ndarray], config_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = write_log(tmp_path / "log.csv", blocks[:3])
    lines = log.read_text().splitlines()
    lines[9] = "1,x,oops,20.0,0.0"
    lines[20] = "1,x,2.0,20.0"
    log.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    argv = ["evaluate", str(log), "--config", str(config_file), "--inputs-per-action", "40"]
    assert main([*argv, "--out", str(out), "--skip-bad", "--no-plot"]) == 0
    captured = capsys.readouterr()
    assert "(2 skipped)" in captured.out
    assert "skipped 2 bad rows" in captured.err
    assert f"{log}:10: column 'vibration'" in captured.err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["skipped"] == 2
    assert summary["rows"] == 120
    assert summary["actions"] == 3


def test_cli_unwritable_out_fails_before_reading(
    tmp_path: Path, config_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    argv = ["evaluate", str(tmp_path / "missing.csv"), "--config", str(config_file)]
    assert main([*argv, "--inputs-per-action", "10", "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert "--out" in err
    assert "cannot write results" in err
    assert "missing.csv" not in err  # the log was never opened


def test_cli_usage_errors(config_file: Path, tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "log.csv", "--config", str(config_file)])
    assert exc.value.code == 2
    with pytest.raises(SystemExit):
        main(["evaluate", "log.csv", "--config", str(config_file), "--inputs-per-action", "3",
              "--action-column", "a"])  # fmt: skip
    assert main(["evaluate", "l.csv", "--config", str(tmp_path / "no.toml"),
                 "--inputs-per-action", "3"]) == 2  # fmt: skip


def test_cli_default_out_dir(
    tmp_path: Path, blocks: list[np.ndarray], config_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    log = write_log(tmp_path / "robot.csv", blocks[:2])
    monkeypatch.chdir(tmp_path)
    argv = ["evaluate", str(log), "--config", str(config_file), "--inputs-per-action", "40"]
    assert main([*argv, "--no-plot"]) == 0
    assert (tmp_path / "robot-sgr" / "actions.csv").exists()


def test_downsampler_keeps_constant_memory_and_exact_stats() -> None:
    ds = _Downsampler(2, capacity=8)
    values = np.arange(1000, dtype=np.float64)
    for v in values:
        ds.add(v, np.array([v, -v]))
    x, mean, lo, hi = ds.series()
    assert ds.sum.shape == (8, 2)  # never grows
    assert len(x) <= 8
    counts = ds.count[: len(x)]
    assert counts.sum() == 1000
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    for k, (s, c) in enumerate(zip(starts, counts, strict=True)):
        chunk = values[s : s + c]
        assert mean[k, 0] == pytest.approx(chunk.mean())
        assert (lo[k, 0], hi[k, 0]) == (chunk.min(), chunk.max())
        assert x[k] == pytest.approx(chunk.mean())


def test_progress_bar_off_when_not_a_tty(
    tmp_path: Path, blocks: list[np.ndarray], config_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = write_log(tmp_path / "log.csv", blocks[:2])
    argv = ["evaluate", str(log), "--config", str(config_file), "--inputs-per-action", "40"]
    assert main([*argv, "--out", str(tmp_path / "o"), "--no-plot"]) == 0
    assert "rows/s]" not in capsys.readouterr().err
    assert os.path.exists(tmp_path / "o" / "actions.csv")


def test_cli_reference_engine(tmp_path: Path, blocks: list[np.ndarray], config_file: Path) -> None:
    log = write_log(tmp_path / "log.csv", [b[:20] for b in blocks[:2]])
    outs = {}
    for engine in ("fast", "reference"):
        out = tmp_path / engine
        argv = ["evaluate", str(log), "--config", str(config_file), "--inputs-per-action", "20"]
        assert main([*argv, "--out", str(out), "--no-plot", "--engine", engine]) == 0
        with (out / "actions.csv").open() as f:
            outs[engine] = [float(r["reward"]) for r in csv.DictReader(f)]
    assert outs["fast"] == pytest.approx(outs["reference"], abs=1e-9)


CONFIG = sgreward.paper_config()


# ---------------------------------------------------------------------- 5. CSV bytes
def _log_with_bad_byte(path: Path, bad_line: int, rows: int = 2000) -> None:
    lines = [b"vibration,temperature,collision"]
    lines += [f"{2 + 0.1 * (i % 5)},20,0".encode() for i in range(rows)]
    lines[bad_line - 1] = lines[bad_line - 1].replace(b".", b".\xff", 1)
    path.write_bytes(b"\n".join(lines) + b"\n")


@pytest.mark.parametrize("bad_line", [3, 60, 1001])
def test_a_bad_byte_is_reported_on_its_own_line(tmp_path, bad_line):
    log = tmp_path / "log.csv"
    _log_with_bad_byte(log, bad_line)
    gen = RewardGenerator.from_config(CONFIG)
    with pytest.raises(SensorInputError, match=rf"log.csv:{bad_line}: column 'vibration': byte"):
        list(evaluate_log(log, gen, inputs_per_action=100))
    replay = evaluate_log(log, RewardGenerator.from_config(CONFIG), 100, skip_bad=True)
    records = list(replay)
    assert replay.skipped == 1
    assert sum(r.n_inputs for r in records) == 1999  # only that row was skipped
