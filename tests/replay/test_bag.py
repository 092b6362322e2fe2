"""ROS 2 bags as sensor logs: bags written by rosbags' own writer, both storages."""

from __future__ import annotations

import csv
import json
import re
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest

from _support import random_blocks
from sgreward import (
    ConfigError,
    RewardGenerator,
    SensorInputError,
    dump_config,
    load_config,
    paper_config,
)
from sgreward.cli import main
from sgreward.replay import evaluate_log
from sgreward.replay.report import write_replay

rosbags = pytest.importorskip("rosbags")

from _support.bags import (  # noqa: E402
    NAMES,
    STAMPED,
    START,
    STEP,
    TS,
    UNSTAMPED,
    T,
    bag_config,
    write_bag,
)
from sgreward.replay.bag import (  # noqa: E402
    BagReading,
    BagSensor,
    evaluate_bag,
    inspect_bag,
    parse_field,
    read_bag_blocks,
)


def write_csv(path: Path, rows: np.ndarray, labels: list[str] | None = None) -> Path:
    """The CSV of the same readings (times as the bag's inputs have them)."""
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", *NAMES, *(["action"] if labels else [])])
        for k, row in enumerate(rows):
            t = (START + k * STEP) / 1e9
            w.writerow([repr(t), *(repr(float(v)) for v in row), *([labels[k]] if labels else [])])
    return path


@pytest.fixture(scope="module")
def readings() -> np.ndarray:
    return np.concatenate(random_blocks(np.random.default_rng(11), 6, n_inputs=50))


def _generator() -> RewardGenerator:
    return RewardGenerator.from_config(paper_config())


def test_field_paths():
    assert parse_field("linear_acceleration.z") == ("linear_acceleration", "z")
    assert parse_field("effort[3]") == ("effort", 3)
    assert parse_field("a.b[2][1].c") == ("a", "b", 2, 1, "c")
    assert parse_field("") == ()
    for bad in ("a..b", "effort[-1]", "1a", "a[x]", "a.", "a b"):
        with pytest.raises(Exception, match="not a message field path"):
            parse_field(bad)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap", "mcap-file"])
@pytest.mark.parametrize("stamped", [True, False])
def test_a_bag_and_the_csv_of_the_same_readings_give_identical_actions_csv(
    tmp_path: Path, readings: np.ndarray, storage: str, stamped: bool
) -> None:
    bag = write_bag(tmp_path / "run", readings, storage.split("-")[0], stamped)
    if storage == "mcap-file":
        bag = shutil.move(bag / "run_0.mcap" if (bag / "run_0.mcap").exists() else next(
            bag.glob("*.mcap")), tmp_path / "run.mcap")  # fmt: skip
        bag = Path(bag)
    log = write_csv(tmp_path / "run.csv", readings)
    config = paper_config()
    sensors = STAMPED if stamped else UNSTAMPED
    replay = evaluate_bag(bag, _generator(), sensors, inputs_per_action=50)
    from_bag = write_replay(replay, tmp_path / "bag-out", config, plot=False)
    csv_replay = evaluate_log(log, _generator(), inputs_per_action=50, time_column="time")
    write_replay(csv_replay, tmp_path / "csv-out", config, plot=False)
    bag_text = (tmp_path / "bag-out" / "actions.csv").read_text()
    assert bag_text == (tmp_path / "csv-out" / "actions.csv").read_text()
    assert len(bag_text.splitlines()) == 7  # header and six actions
    assert from_bag["rows"] == 300
    assert from_bag["waiting"] == 0
    assert from_bag["time"] == ("header stamps" if stamped else "receive time (no header on /temp)")
    assert from_bag["topic_messages"]["/joints"] == 300


def test_labels_on_a_topic_cut_actions_as_an_action_column_does(
    tmp_path: Path, readings: np.ndarray
) -> None:
    labels = [f"a{k // 37}" for k in range(len(readings))]  # actions of 37 inputs
    bag = write_bag(tmp_path / "run", readings, "mcap", labels=labels)
    log = write_csv(tmp_path / "run.csv", readings, labels)
    replay = evaluate_bag(bag, _generator(), STAMPED, action_topic="/action")
    write_replay(replay, tmp_path / "bag-out", paper_config(), plot=False)
    csv_replay = evaluate_log(log, _generator(), action_column="action", time_column="time")
    write_replay(csv_replay, tmp_path / "csv-out", paper_config(), plot=False)
    a = (tmp_path / "bag-out" / "actions.csv").read_text().splitlines()
    b = (tmp_path / "csv-out" / "actions.csv").read_text().splitlines()
    assert a[1:] == b[1:]
    assert a[0] == b[0]
    assert len(a) == 1 + 9  # ceil(300 / 37)


def test_one_bag_reading_serves_both_readers_and_is_not_mixed_with_keywords(
    tmp_path: Path, readings: np.ndarray
) -> None:
    bag = write_bag(tmp_path / "run", readings)
    reading = BagReading(action_duration=1.0)
    by_reading = list(read_bag_blocks(bag, STAMPED, reading=reading).blocks())
    by_keywords = list(read_bag_blocks(bag, STAMPED, action_duration=1.0).blocks())
    assert [b.shape for b, _, _ in by_reading] == [b.shape for b, _, _ in by_keywords]
    replay = evaluate_bag(bag, _generator(), STAMPED, reading=reading)
    assert len(list(replay)) == 6
    with pytest.raises(ConfigError, match=r"give reading or \['skip_bad'\], not both"):
        evaluate_bag(bag, _generator(), STAMPED, skip_bad=True, reading=reading)
    with pytest.raises(ConfigError, match=r"read_bag_blocks: give reading or \['skip_bad'\]"):
        read_bag_blocks(bag, STAMPED, skip_bad=True, reading=reading)
    with pytest.raises(ConfigError, match="exactly one of"):
        BagReading(inputs_per_action=10, action_duration=1.0)


def test_fixed_duration_actions(tmp_path: Path, readings: np.ndarray) -> None:
    bag = write_bag(tmp_path / "run", readings)
    blocks = list(read_bag_blocks(bag, STAMPED, action_duration=1.0).blocks())
    assert [b.shape[0] for b, _, _ in blocks] == [50] * 6  # 50 Hz, one second each
    np.testing.assert_array_equal(np.concatenate([b for b, _, _ in blocks]), readings)


def test_inspect_lists_topics_types_counts_and_numeric_fields(
    tmp_path: Path, readings: np.ndarray, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = write_bag(tmp_path / "run", readings, "mcap")
    topics = {t.topic: t for t in inspect_bag(bag)}
    assert topics["/joints"].msgtype == "sensor_msgs/msg/JointState"
    assert topics["/joints"].count == 300
    assert "effort[1]" in topics["/joints"].fields
    assert "name[0]" not in topics["/joints"].fields  # strings are not numbers
    assert "linear_acceleration.z" in topics["/imu"].fields
    assert topics["/imu"].stamped
    assert main(["inspect", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "/joints  sensor_msgs/msg/JointState  300 messages, header stamps" in out
    assert "  linear_acceleration.z" in out
    assert "  orientation_covariance[0..8]" in out
    assert main(["inspect", str(bag), "--json"]) == 0
    assert {t["topic"] for t in json.loads(capsys.readouterr().out)} == {
        "/joints",
        "/imu",
        "/action",
    }


@pytest.mark.parametrize(
    ("sensor", "message"),
    [
        (
            BagSensor("vibration", "/nope", "x"),
            "topic '/nope' (sensor 'vibration') is not in the bag",
        ),
        (
            BagSensor("vibration", "/joints", "positions[0]"),
            "topic '/joints' field 'positions[0]' (sensor 'vibration'): "
            "sensor_msgs/msg/JointState has no field 'positions'",
        ),
        (
            BagSensor("vibration", "/joints", "name[0]"),
            "field 'name[0]' (sensor 'vibration'): name[0] is a string, not a number",
        ),
        (
            BagSensor("vibration", "/joints", "header.frame_id"),
            "header.frame_id is a string, not a number",
        ),
        (BagSensor("vibration", "/joints", "position"), "position is an array: give one element"),
        (BagSensor("vibration", "/imu", "linear_acceleration"), "is a message"),
        (BagSensor("vibration", "/imu", "orientation_covariance[9]"), "holds 9 elements"),
        (BagSensor("vibration", "/joints", ""), "give its field; numeric fields: header.stamp"),
    ],
)
def test_unknown_topics_and_fields_are_refused_naming_topic_and_field(
    tmp_path: Path, readings: np.ndarray, sensor: BagSensor, message: str
) -> None:
    bag = write_bag(tmp_path / "run", readings[:20])
    sensors = [sensor, *STAMPED[1:]]
    with pytest.raises(SensorInputError, match=re.escape(message)):
        list(evaluate_bag(bag, _generator(), sensors, inputs_per_action=10, skip_bad=True))


def test_bad_messages_raise_or_are_skipped_and_counted(
    tmp_path: Path, readings: np.ndarray
) -> None:
    rows = readings[:100].copy()
    rows[10, 0] = np.nan  # a non-finite reading
    stamps = [START + k * STEP for k in range(100)]
    stamps[50] = stamps[48]  # out of order on /joints (and /imu)
    bag = write_bag(tmp_path / "run", rows, stamps=stamps)
    with pytest.raises(SensorInputError, match=r"topic '/joints', message 11 field 'position\[0\]'"
                       r": nan is not a finite number \(pass --skip-bad"):  # fmt: skip
        list(evaluate_bag(bag, _generator(), STAMPED, inputs_per_action=10))
    replay = evaluate_bag(bag, _generator(), STAMPED, inputs_per_action=10, skip_bad=True)
    records = list(replay)
    summary = replay.source_summary()
    assert replay.skipped == 3  # the NaN, and message 51 of both topics
    assert summary["skipped_reasons"] == {"not finite": 1, "out of order": 2}
    assert any("out of order" in m for m in replay.skipped_examples)
    assert sum(r.n_inputs for r in records) == 98
    bag = write_bag(tmp_path / "ordered-nan-free", readings[:100], stamps=stamps)
    with pytest.raises(
        SensorInputError,
        match=r"topic '/imu', message 51: stamp .* s is before the previous one on the topic",
    ):
        list(evaluate_bag(bag, _generator(), STAMPED, inputs_per_action=10))


def test_a_bad_bag_path_is_a_clear_error(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(SensorInputError, match="not a rosbag2 folder"):
        inspect_bag(tmp_path / "empty")
    with pytest.raises(SensorInputError, match="no such bag"):
        inspect_bag(tmp_path / "missing.mcap")
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file")
    with pytest.raises(SensorInputError, match="cannot read the bag"):
        inspect_bag(tmp_path / "junk.mcap")


def test_raw_float64_matches_the_serializer() -> None:
    msg = T["std_msgs/msg/Float64"](data=2.25)
    assert bytes(TS.serialize_cdr(msg, msg.__msgtype__)) == b"\x00\x01\x00\x00" + struct.pack(
        "<d", 2.25
    )


def test_cli_evaluate_refuses_csv_options_for_a_bag(
    tmp_path: Path, readings: np.ndarray, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = write_bag(tmp_path / "run", readings[:20])
    config = tmp_path / "c.toml"
    config.write_text(dump_config(paper_config()))
    argv = ["evaluate", str(bag), "--config", str(config), "--action-column", "a"]
    assert main(argv) == 2
    assert "--action-column is for a CSV log" in capsys.readouterr().err
    log = write_csv(tmp_path / "run.csv", readings[:20])
    assert main(["evaluate", str(log), "--config", str(config), "--action-duration", "1"]) == 2
    assert "--action-duration is for a ROS 2 bag" in capsys.readouterr().err
    # a config without topics: told what to add
    assert main(["evaluate", str(bag), "--config", str(config), "--inputs-per-action", "10"]) == 2
    assert "needs each sensor's topic" in capsys.readouterr().err


def test_topic_and_field_round_trip_through_a_config(tmp_path: Path) -> None:
    path = tmp_path / "robot.toml"
    path.write_text(bag_config())
    config = load_config(path)
    assert [(s.topic, s.field) for s in config.sensors] == [
        ("/joints", "position[0]"),
        ("/imu", "linear_acceleration.z"),
        ("/joints", "effort[1]"),
    ]
    assert load_config(path).replace(source=None) == config.replace(source=None)
    assert "topic" not in dump_config(paper_config())  # no topic, nothing written


def test_cli_from_a_bag_to_a_config_and_its_evaluation(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """sgreward calibrate BAG, then sgreward evaluate BAG with the config it wrote."""
    rng = np.random.default_rng(3)
    n = 300 * 50
    rows = np.column_stack(
        [2.0 + 0.5 * rng.uniform(-1, 1, n), 20.0 + rng.normal(0, 0.3, n), np.zeros(n)]
    )
    bag = write_bag(tmp_path / "normal", rows, "mcap")
    base = tmp_path / "base.toml"
    base.write_text(bag_config())
    out = tmp_path / "cal" / "robot.toml"
    argv = ["calibrate", str(bag), "--config", str(base), "--out", str(out),
            "--action-duration", "1", "--false-alarm", "1e-2", "--range", "collision=0:1",
            "--no-plot"]  # fmt: skip
    assert main(argv) == 0, capsys.readouterr().err
    assert "calibrated 3 sensors from 300 actions (15000 rows)" in capsys.readouterr().out
    config = load_config(out)
    assert [(s.topic, s.field) for s in config.sensors] == [
        (s.topic, s.field) for s in STAMPED
    ]  # the topics and fields are kept
    held = write_bag(tmp_path / "held", rows[:2500], "sqlite3")
    result = tmp_path / "eval"
    argv = ["evaluate", str(held), "--config", str(out), "--action-duration", "1",
            "--out", str(result), "--no-plot"]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "evaluated 50 actions from 2500 rows (0 skipped)" in printed
    assert "times: header stamps" in printed
    summary = json.loads((result / "summary.json").read_text())
    assert summary["time"] == "header stamps"
    assert summary["sources"]["temperature"] == {"topic": "/imu", "field": "linear_acceleration.z"}
    # calibrate reads --reorder-window as evaluate does (it ignored the option before)
    argv = ["calibrate", str(bag), "--config", str(base), "--out", str(tmp_path / "y.toml"),
            "--action-duration", "1", "--reorder-window", "-1"]  # fmt: skip
    assert main(argv) == 2
    assert "--reorder-window must be >= 0" in capsys.readouterr().err


def test_a_label_topic_must_not_carry_sensors(tmp_path: Path, readings: np.ndarray) -> None:
    bag = write_bag(tmp_path / "run", readings[:20], labels=["a"] * 20)
    with pytest.raises(ConfigError, match="also carries sensors"):
        list(evaluate_bag(bag, _generator(), STAMPED, action_topic="/joints"))
    with pytest.raises(SensorInputError, match=r"topic '/nope' \(the action topic\)"):
        list(evaluate_bag(bag, _generator(), STAMPED, action_topic="/nope"))
