"""Real logs (issue 35, goal 6): date-and-time stamps, ';'-separated files, label columns,
a calibrated state carried into ``evaluate``, several logs in one call, and what a short
log supports."""

from __future__ import annotations

import csv
import datetime
import json
from pathlib import Path

import numpy as np
import pytest

from _support import linear_base
from sgreward import ConfigError, RewardGenerator, SensorInputError, dump_config
from sgreward.calibration import fit_calibration
from sgreward.calibration.report import support
from sgreward.cli import main
from sgreward.replay import LogReplay, evaluate_log
from sgreward.replay._csv_text import cell_time, check_delimiter, detect_delimiter, parse_stamp
from sgreward.replay.log import read_header

START = datetime.datetime(2020, 3, 9, 10, 14, 33, tzinfo=datetime.UTC)
SENSORS = ("Current", "Pressure")


def machine_log(
    path: Path, rows: int, seed: int = 0, stamp: str = "skab", spike: bool = False
) -> Path:
    """A SKAB-like log: a date-and-time column, two sensors and two label columns.

    ``stamp``: ``"skab"`` (2020-03-09 10:14:33), ``"iso"`` (2020-03-09T11:14:33.500+01:00,
    half a second later)
    or ``"zulu"`` (2020-03-09T10:14:33Z). With ``spike``, a current spike at row ``rows - 5``.
    """
    rng = np.random.default_rng(seed)
    with path.open("w", newline="") as f:
        w = csv.writer(f, delimiter=";")
        w.writerow(["datetime", *SENSORS, "anomaly", "changepoint"])
        for k in range(rows):
            t = START + datetime.timedelta(seconds=k)
            if stamp == "skab":
                text = t.strftime("%Y-%m-%d %H:%M:%S")
            elif stamp == "iso":
                text = (
                    (t + datetime.timedelta(milliseconds=500))
                    .astimezone(datetime.timezone(datetime.timedelta(hours=1)))
                    .isoformat(timespec="milliseconds")
                )
            else:
                text = t.strftime("%Y-%m-%dT%H:%M:%SZ")
            current = 1.3 + 0.05 * rng.standard_normal() + (5.0 if spike and k == rows - 5 else 0.0)
            pressure = 0.5 + 0.3 * np.sin(k / 7.0) + 0.02 * rng.standard_normal()
            w.writerow([text, f"{current:.6f}", f"{pressure:.6f}", "0.0", "0.0"])
    return path


def test_stamps_read_as_seconds_since_the_epoch() -> None:
    epoch = START.timestamp()
    assert parse_stamp("2020-03-09 10:14:33") == epoch
    assert parse_stamp("2020-03-09T10:14:33Z") == epoch
    assert parse_stamp("2020-03-09T11:14:33.5+01:00") == epoch + 0.5
    assert parse_stamp("2020-03-09") == START.replace(hour=0, minute=0, second=0).timestamp()
    for bad in ("soon", "2020-13-09 10:00:00", "10:14:33", "1583748873"):
        assert parse_stamp(bad) is None
    assert cell_time(Path("log.csv"), ["12.5"], 0, "t", 2) == (12.5, False)
    assert cell_time(Path("log.csv"), ["2020-03-09 10:14:33"], 0, "t", 2) == (epoch, True)


def test_delimiter_detected_and_checked() -> None:
    assert detect_delimiter("datetime;Current;Pressure\n") == ";"
    assert detect_delimiter("a\tb\tc\n") == "\t"
    assert detect_delimiter("a,b;c\n") == ","  # a tie keeps ','
    assert detect_delimiter("vibration\n") == ","
    assert check_delimiter("tab") == "\t"
    assert check_delimiter(None) is None
    for bad in ("ab", '"', "1", "\n", ""):
        with pytest.raises(ValueError, match="delimiter must be one character"):
            check_delimiter(bad)


@pytest.mark.parametrize("stamp", ["skab", "iso", "zulu"])
def test_evaluate_log_reads_stamps_and_semicolons(tmp_path: Path, stamp: str) -> None:
    log = machine_log(tmp_path / "m.csv", 60, stamp=stamp)
    cal = fit_calibration(
        [np.ones((5, 2)) + np.random.default_rng(k).normal(0, 0.1, (5, 2)) for k in range(40)],
        list(SENSORS),
        false_alarm=0.05,
        base=linear_base(),
    )
    replay = evaluate_log(
        log, RewardGenerator.from_config(cal.config), inputs_per_action=10, time_column="datetime"
    )
    records = list(replay)
    assert replay.delimiter == ";"
    assert replay.stamped
    assert len(records) == 6
    t0 = START.timestamp() + (0.5 if stamp == "iso" else 0.0)
    assert [r.t_start for r in records] == [t0 + 10 * k for k in range(6)]
    assert records[-1].t_end == t0 + 59


def test_wrong_delimiter_suggests_delimiter_not_skip_bad(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = machine_log(tmp_path / "m.csv", 30)
    gen = RewardGenerator.from_config(
        fit_calibration(
            [np.random.default_rng(k).normal(1, 0.1, (5, 2)) for k in range(40)],
            list(SENSORS),
            false_alarm=0.05,
            base=linear_base(),
        ).config
    )
    with pytest.raises(SensorInputError, match=r"m\.csv:1: .*pass --delimiter ';'") as err:
        list(evaluate_log(log, gen, inputs_per_action=10, delimiter=","))
    assert "--skip-bad" not in str(err.value)
    out = tmp_path / "cal" / "c.toml"
    code = main(["calibrate", str(log), "--inputs-per-action", "5", "--delimiter", ",",
                 "--out", str(out), "--no-plot"])  # fmt: skip
    assert code == 2
    message = capsys.readouterr().err
    assert "pass --delimiter ';'" in message
    assert "--skip-bad" not in message
    with pytest.raises(ConfigError, match="delimiter must be one character"):
        evaluate_log(log, gen, inputs_per_action=10, delimiter="ab")


def test_calibrate_leaves_out_time_and_labels_then_evaluate_starts_warm(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    normal = machine_log(tmp_path / "normal.csv", 400, seed=1)
    later = machine_log(tmp_path / "later.csv", 100, seed=2, stamp="iso", spike=True)
    config = tmp_path / "base.toml"
    config.write_text(dump_config(linear_base()), encoding="utf-8")
    out, state = tmp_path / "cal" / "robot.toml", tmp_path / "cal" / "state.npz"
    argv = ["calibrate", str(normal), "--inputs-per-action", "5", "--false-alarm", "0.001",
            "--config", str(config), "--out", str(out), "--state", str(state),
            "--no-plot"]  # fmt: skip
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "column 'datetime' taken as time" in captured.err
    assert "['anomaly', 'changepoint'] look like labels" in captured.err
    summary = json.loads((out.parent / "calibration.json").read_text())
    assert [s["name"] for s in summary["sensors"]] == list(SENSORS)
    # 80 actions cannot set 1e-3 empirically: conservative bounds, and said so
    assert {m for s in summary["sensors"] for m in s["method"].values()} <= {"bound", "off"}
    assert any("conservative bound" in line for line in summary["support"])
    assert "what the log supports:" in captured.out

    # evaluate: fresh, the first 20 actions (100 inputs: the predictor's history) warm up;
    # from the calibrated state none does, and the spike 5 rows from the end is an alarm
    fresh, warm = tmp_path / "fresh", tmp_path / "warm"
    ev = ["evaluate", str(later), "--config", str(out), "--inputs-per-action", "5",
          "--time-column", "datetime", "--no-plot"]  # fmt: skip
    assert main([*ev, "--out", str(fresh)]) == 0
    assert main([*ev, "--out", str(warm), "--state", str(state)]) == 0
    rows = {
        name: list(csv.DictReader((tmp_path / name / "actions.csv").open()))
        for name in ("fresh", "warm")
    }
    assert sum(int(r["warming_up"]) for r in rows["fresh"]) == 20
    assert sum(int(r["warming_up"]) for r in rows["warm"]) == 0
    assert rows["warm"][-1]["alarm"] == "1"  # the spike at row 95
    assert float(rows["warm"][0]["t_start"]) == START.timestamp() + 0.5
    assert "why" not in rows["warm"][0]
    # --why: the spike is the current's; Eq. 1 (E_M) or Eq. 4 (E_P) fell below 0.5
    why = tmp_path / "why"
    assert main([*ev, "--out", str(why), "--state", str(state), "--why"]) == 0
    explained = list(csv.DictReader((why / "actions.csv").open()))
    assert [r["alarm"] for r in explained] == [r["alarm"] for r in rows["warm"]]
    assert explained[-1]["why"].startswith("Current: E_")
    assert all(r["why"] == "" for r in explained if r["alarm"] == "0")
    assert main([*ev, "--out", str(why), "--why", "--engine", "reference"]) == 2


def test_state_must_match_the_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = machine_log(tmp_path / "m.csv", 200)
    config = tmp_path / "base.toml"
    config.write_text(dump_config(linear_base()), encoding="utf-8")
    out, state = tmp_path / "a" / "a.toml", tmp_path / "a" / "s.npz"
    base = ["calibrate", str(log), "--inputs-per-action", "5", "--false-alarm", "0.05",
            "--config", str(config), "--no-plot"]  # fmt: skip
    assert main([*base, "--out", str(out), "--state", str(state)]) == 0
    other = tmp_path / "b" / "b.toml"
    assert main([*base, "--out", str(other), "--exclude", "Pressure"]) == 0
    capsys.readouterr()
    argv = ["evaluate", str(log), "--config", str(other), "--inputs-per-action", "5",
            "--state", str(state), "--out", str(tmp_path / "e")]  # fmt: skip
    assert main(argv) == 2
    assert "saved for other sensors or constants" in capsys.readouterr().err


def test_exclude_and_constant_column_hint(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = machine_log(tmp_path / "m.csv", 200)
    out = tmp_path / "c" / "c.toml"
    argv = ["calibrate", str(log), "--inputs-per-action", "5", "--false-alarm", "0.05",
            "--out", str(out), "--no-plot", "--sensors", "Current", "anomaly"]  # fmt: skip
    assert main(argv) == 2
    assert "--exclude NAME" in capsys.readouterr().err
    assert main([*argv, "--exclude", "anomoly"]) == 2
    assert "--exclude ['anomoly']: not columns of" in capsys.readouterr().err
    assert main([*argv, "--exclude", "anomaly"]) == 0
    summary = json.loads((out.parent / "calibration.json").read_text())
    assert [s["name"] for s in summary["sensors"]] == ["Current"]


def test_several_logs_in_one_call(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    logs = []
    for folder in ("valve1", "valve2"):  # the same stem twice: folders named parent-stem
        (tmp_path / folder).mkdir()
        logs.append(machine_log(tmp_path / folder / "0.csv", 50 + 10 * len(logs)))
    cal = fit_calibration(
        [np.random.default_rng(k).normal((1.3, 0.5), 0.2, (5, 2)) for k in range(60)],
        list(SENSORS),
        false_alarm=0.05,
        base=linear_base(),
    )
    config = tmp_path / "c.toml"
    config.write_text(dump_config(cal.config), encoding="utf-8")
    out = tmp_path / "out"
    argv = ["evaluate", *map(str, logs), "--config", str(config), "--inputs-per-action", "5",
            "--time-column", "datetime", "--out", str(out), "--no-plot"]  # fmt: skip
    assert main(argv) == 0
    table = list(csv.DictReader((out / "logs.csv").open()))
    assert [r["out"] for r in table] == ["valve1-0", "valve2-0"]
    assert [int(r["rows"]) for r in table] == [50, 60]
    assert [int(r["actions"]) for r in table] == [10, 12]
    for row in table:
        summary = json.loads((out / row["out"] / "summary.json").read_text())
        assert summary["alarms"] == int(row["alarms"])
    assert "evaluated 2 logs" in capsys.readouterr().out
    assert main([*argv[:-3], "--no-plot"]) == 2  # several logs need --out
    assert "several logs need --out" in capsys.readouterr().err


def test_read_header_finds_stamp_columns(tmp_path: Path) -> None:
    header = read_header(machine_log(tmp_path / "m.csv", 3))
    assert header.delimiter == ";"
    assert header.names[:3] == ["datetime", *SENSORS]
    assert header.stamp_columns() == ["datetime"]


def test_support_says_what_a_short_log_can_show() -> None:
    rng = np.random.default_rng(4)
    # SKAB's shape: 400 rows of 8 sensors, 5 rows per action, 0.01 asked over 24 tests
    blocks = [rng.normal(np.arange(1, 9), 0.1, (5, 8)) for _ in range(80)]
    names = [f"s{j}" for j in range(8)]
    cal = fit_calibration(blocks, names, false_alarm=0.01, base=linear_base())
    n = cal.n_actions - cal.warmup
    lines = support(cal)
    if cal.measured == 0:
        assert f"below {3 / n:.2g} (95%, 3/n)" in lines[0]
    assert any(f"{cal.tests} tests" in line for line in lines)
    methods = {m for s in cal.sensors for m in s.methods.values()}
    assert "bound" in methods
    assert cal.blocks is not None
    assert len(cal.blocks.rates) == 4
    assert sum(cal.blocks.actions) == n


def test_small_log_refused_on_request_and_fast_tails(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = machine_log(tmp_path / "m.csv", 400)
    base = ["calibrate", str(log), "--inputs-per-action", "5", "--false-alarm", "0.001",
            "--no-plot"]  # fmt: skip
    assert main([*base, "--out", str(tmp_path / "r" / "r.toml"), "--small-log", "refuse"]) == 2
    assert "too little normal data" in capsys.readouterr().err
    assert main([*base, "--out", str(tmp_path / "f" / "f.toml"), "--fast-tails"]) == 0
    assert (tmp_path / "f" / "f.toml").exists()


def test_time_column_read_by_calibrate_when_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = machine_log(tmp_path / "m.csv", 200)
    lines = log.read_text().splitlines()
    lines[50] = "soon" + lines[50][len("2020-03-09 10:15:22") :]
    log.write_text("\n".join(lines) + "\n")
    out = tmp_path / "c" / "c.toml"
    argv = ["calibrate", str(log), "--inputs-per-action", "5", "--false-alarm", "0.05",
            "--out", str(out), "--no-plot"]  # fmt: skip
    assert main(argv) == 0  # not named: left out as the time, not read
    capsys.readouterr()
    assert main([*argv, "--time-column", "datetime"]) == 2  # named: read as evaluate reads it
    err = capsys.readouterr().err
    assert "m.csv:51: column 'datetime': 'soon' is not a number of seconds nor a date" in err


def test_evaluate_option_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = machine_log(tmp_path / "m.csv", 50)
    config = tmp_path / "c.toml"
    config.write_text(dump_config(linear_base()), encoding="utf-8")
    argv = ["evaluate", str(log), "--config", str(config), "--inputs-per-action", "5",
            "--out", str(tmp_path / "o")]  # fmt: skip
    assert main([*argv, "--delimiter", "ab"]) == 2
    assert "delimiter must be one character" in capsys.readouterr().err
    assert main([*argv, "--state", str(tmp_path / "s.npz"), "--engine", "reference"]) == 2
    assert "--state is a state of the fast engine" in capsys.readouterr().err
    assert main(["evaluate", str(log), str(log), "--config", str(config),
                 "--inputs-per-action", "5", "--out", str(tmp_path / "o2")]) == 2  # fmt: skip
    assert "share the output folder" in capsys.readouterr().err


def test_a_decimal_comma_is_named(tmp_path: Path) -> None:
    log = tmp_path / "eu.csv"
    log.write_text("Current;Pressure\n1,5;0,25\n", encoding="utf-8")
    gen = RewardGenerator.from_config(
        fit_calibration(
            [np.random.default_rng(k).normal(1, 0.1, (5, 2)) for k in range(40)],
            list(SENSORS),
            false_alarm=0.05,
            base=linear_base(),
        ).config
    )
    with pytest.raises(SensorInputError, match=r"eu\.csv:2: column 'Current': '1,5' is not a "
                       r"number: a decimal comma \(write '1\.5'\)"):  # fmt: skip
        list(evaluate_log(log, gen, inputs_per_action=1))


def test_why_is_the_same_for_a_streamed_action(tmp_path: Path) -> None:
    log = machine_log(tmp_path / "m.csv", 120, spike=True)
    cal = fit_calibration(
        [np.random.default_rng(k).normal((1.3, 0.5), (0.05, 0.2), (5, 2)) for k in range(60)],
        list(SENSORS),
        false_alarm=0.05,
        base=linear_base(),
    )
    out = []
    for chunk in (10_000, 7):  # one block per action, or input by input past 7 rows
        assert cal.generator is not None
        replay = LogReplay(log, cal.generator.copy(), inputs_per_action=30, chunk_rows=chunk)
        replay.explain = True
        out.append([(r.why, r.result.reward) for r in replay])
    assert out[0] == out[1]
    assert any(why for why, _ in out[0])
