"""Damaged and hostile ROS 2 bags: every failure one line naming the file, never a hang.

Bags are written by rosbags' own writer (tests/replay/test_bag.py's ``write_bag``) and then
damaged: a truncated sqlite3 database, an MCAP chunk whose index lies about its size,
``metadata.yaml`` with bad counts, bad YAML or a FIFO in place of a file, message
definitions that clash with the standard ones or fan out to millions of fields.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sgreward import ConfigError, SensorInputError
from sgreward.cli import main

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag2 import Writer  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from _support import within  # noqa: E402
from _support.bags import STAMPED, STORAGES, TS, write_bag  # noqa: E402
from sgreward.replay._bag_schema import MAX_FIELDS_VISITED  # noqa: E402
from sgreward.replay.bag import BagReading, BagSensor, inspect_bag, read_bag_blocks  # noqa: E402

ROWS = np.random.default_rng(34).uniform(0.0, 5.0, (400, 3))


def blocks(path: Path, **options: Any) -> tuple[list[np.ndarray], Any]:
    reader = read_bag_blocks(path, STAMPED, inputs_per_action=10, **options)
    with within(60):
        return [b for b, _, _ in reader.blocks()], reader


def refused(run: Callable[[], object]) -> str:
    with within(60), pytest.raises((SensorInputError, ConfigError)) as info:
        run()
    text = str(info.value)
    assert "\n" not in text, text
    return text


# ------------------------------------------------------------- 1: damage found mid-stream
def test_a_truncated_sqlite3_bag_names_the_message_and_skip_bad_keeps_the_actions_before(
    tmp_path: Path,
) -> None:
    whole, _ = blocks(write_bag(tmp_path / "whole", ROWS, "sqlite3"))
    bag = write_bag(tmp_path / "cut", ROWS, "sqlite3")
    db = next(bag.glob("*.db3"))
    data = db.read_bytes()
    db.write_bytes(data[: int(len(data) * 0.995)])  # its last 0.5%: the engine's corruption
    text = refused(lambda: blocks(bag))
    assert str(bag) in text
    assert "damaged at message" in text
    assert "--skip-bad" in text
    kept, reader = blocks(bag, skip_bad=True)
    assert reader.skipped_reasons == {"damaged tail": 1}
    assert 0 < len(kept) <= len(whole)
    for a, b in zip(kept[:-1], whole, strict=False):  # the last kept action may be cut short
        np.testing.assert_array_equal(a, b)


def _mcap_chunk_indexes(data: bytes) -> list[int]:
    """Offsets of the Chunk Index records (opcode 0x08) in an MCAP file's summary."""
    pos, found = 8, []
    while pos + 9 <= len(data):
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        if op == 0x08:
            found.append(pos)
        if op == 0x02 or length > len(data):  # the footer
            break
        pos += 9 + length
    return found


def test_an_mcap_chunk_of_a_damaged_length_names_the_message_and_skip_bad_keeps_the_rest(
    tmp_path: Path,
) -> None:
    rows = np.random.default_rng(1).uniform(0.0, 5.0, (2600, 3))  # > 1 MiB: two chunks
    whole, _ = blocks(write_bag(tmp_path / "whole", rows, "mcap"))
    bag = write_bag(tmp_path / "cut", rows, "mcap")
    mcap = next(bag.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    index = _mcap_chunk_indexes(bytes(data))
    assert len(index) >= 2
    body = index[-1] + 9 + 32  # the last chunk's index, after its four times and offsets
    (n,) = struct.unpack_from("<I", data, body)
    at = body + 4 + n + 8  # past the message index offsets and their length
    (k,) = struct.unpack_from("<I", data, at)
    at += 4 + k  # past the compression name: compressed_size
    (size,) = struct.unpack_from("<Q", data, at)
    struct.pack_into("<Q", data, at, size + 10**6)  # a chunk longer than the file
    mcap.write_bytes(bytes(data))
    text = refused(lambda: blocks(bag))
    assert str(bag) in text
    assert "damaged at message" in text
    kept, reader = blocks(bag, skip_bad=True)
    assert reader.skipped_reasons == {"damaged tail": 1}
    assert 0 < len(kept) < len(whole)
    for a, b in zip(kept[:-1], whole, strict=False):
        np.testing.assert_array_equal(a, b)


# ------------------------------------------------------------------ 2: bad metadata
def _edit_metadata(bag: Path, old: str, new: str) -> None:
    meta = bag / "metadata.yaml"
    text = meta.read_text()
    assert old in text
    meta.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_a_message_count_that_is_not_an_integer_is_one_line(tmp_path: Path, storage: str) -> None:
    bag = write_bag(tmp_path / "b", ROWS, storage)
    _edit_metadata(bag, "message_count: 400", "message_count: four hundred")
    for run in (lambda: blocks(bag), lambda: inspect_bag(bag)):
        text = refused(run)
        assert "metadata.yaml" in text
        assert "message_count must be an integer" in text


def test_a_message_type_the_bag_does_not_define_is_one_line(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "b", ROWS, "sqlite3")
    _edit_metadata(bag, "type: sensor_msgs/msg/Imu", "type: my_msgs/msg/Unknown")
    text = refused(lambda: blocks(bag))
    assert "'/imu'" in text
    assert "my_msgs/msg/Unknown" in text
    assert "is not defined in the bag" in text
    listed = {t.topic: t for t in inspect_bag(bag)}
    assert "not defined" in listed["/imu"].note
    assert listed["/imu"].fields == ()
    assert listed["/joints"].fields  # the other topics are listed as before


HEADER_CLASH = """std_msgs/Header header
float64 value
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
int32 extra
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_a_bag_defining_a_standard_type_otherwise_is_one_line(tmp_path: Path, storage: str) -> None:
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(HEADER_CLASH, "my_msgs/msg/Reading"))
    bag = tmp_path / "b"
    with Writer(bag, version=9, storage_plugin=STORAGES[storage]) as w:
        conn = w.add_connection("/reading", "my_msgs/msg/Reading", typestore=store)
        types = store.types
        header = types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="", extra=3
        )
        msg = types["my_msgs/msg/Reading"](header=header, value=1.0)
        w.write(conn, 1, store.serialize_cdr(msg, "my_msgs/msg/Reading"))
    sensors = [BagSensor("vibration", "/reading", "value")]
    for run in (
        lambda: list(read_bag_blocks(bag, sensors, inputs_per_action=1).blocks()),
        lambda: inspect_bag(bag),
    ):
        text = refused(run)
        assert "clash with the standard ones" in text
        assert "std_msgs/msg/Header" in text


# ---------------------------------------------------------- 3: numbers that overflow later
@pytest.mark.parametrize(
    ("options", "expected"),
    [
        ({"action_duration": 5e-324}, ">= 1e-09 and <= 1e+09 seconds"),
        ({"action_duration": 1e300}, ">= 1e-09 and <= 1e+09 seconds"),
        ({"inputs_per_action": 10, "reorder_window": 1e300}, ">= 0 and <= 3600 seconds"),
        ({"inputs_per_action": 10, "reorder_window": float("nan")}, "<= 3600 seconds"),
        ({"inputs_per_action": 10, "reorder_window": "1"}, "<= 3600 seconds"),
        ({"inputs_per_action": 10**12}, "[1, 1000000000]"),
    ],
)
def test_options_outside_what_the_arithmetic_holds_are_refused_with_the_range(
    options: dict[str, Any], expected: str
) -> None:
    with pytest.raises(ConfigError) as info:
        BagReading(**options)
    assert expected in str(info.value)


@pytest.mark.parametrize(
    ("option", "value", "expected"),
    [
        ("--action-duration", "5e-324", "--action-duration must be >= 1e-09"),
        ("--reorder-window", "1e300", "--reorder-window must be >= 0 and <= 3600"),
    ],
)
def test_the_command_line_refuses_them_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], option: str, value: str, expected: str
) -> None:
    from _support.bags import bag_config

    bag = write_bag(tmp_path / "b", ROWS[:20], "mcap")
    config = tmp_path / "c.toml"
    config.write_text(bag_config())
    argv = ["evaluate", str(bag), "--config", str(config), "--out", str(tmp_path / "o")]
    argv += ["--inputs-per-action", "5"] if option == "--reorder-window" else []
    assert main([*argv, option, value]) == 2
    err = capsys.readouterr().err
    assert expected in err, err
    assert err.count("\n") == 1, err


# ------------------------------------------------------- 4: FIFOs and devices in a bag
@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
@pytest.mark.parametrize("what", ["data", "metadata", "zero"])
def test_fifos_and_devices_in_a_bag_folder_are_refused_unread(
    tmp_path: Path, storage: str, what: str
) -> None:
    bag = write_bag(tmp_path / "b", ROWS[:20], storage)
    target = next(bag.glob("*.db3" if storage == "sqlite3" else "*.mcap"))
    if what != "data":
        target = bag / "metadata.yaml"
    target.unlink()
    if what == "zero":
        target.symlink_to("/dev/zero")
    else:
        os.mkfifo(target)
    for run in (lambda: blocks(bag), lambda: inspect_bag(bag)):
        text = refused(run)
        assert str(target) in text
        assert "not a regular file" in text


def test_a_fifo_named_mcap_is_refused_unread(tmp_path: Path) -> None:
    fifo = tmp_path / "x.mcap"
    os.mkfifo(fifo)
    assert "not a regular file (a FIFO" in refused(lambda: inspect_bag(fifo))


def test_an_oversized_metadata_file_is_refused_before_it_is_read(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "b", ROWS[:20], "sqlite3")
    with (bag / "metadata.yaml").open("a") as f:
        f.truncate(64 << 20)  # sparse: 64 MiB of zeros on no disk
    assert "more than 16777216" in refused(lambda: inspect_bag(bag))


# ---------------------------------------------------- 5: definitions that fan out
def _fan_out(levels: int, width: int) -> str:
    """``my_msgs/msg/L0``: ``levels`` of ``width`` sub-messages each, a float at the bottom."""
    parts = []
    for k in range(levels):
        body = "\n".join(f"L{k + 1} f{j}" for j in range(width))
        parts.append(body if k == 0 else f"MSG: my_msgs/L{k}\n{body}")
    parts.append(f"MSG: my_msgs/L{levels}\nfloat64 x")
    return ("\n" + "=" * 80 + "\n").join(parts) + "\n"


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_a_definition_that_fans_out_is_listed_up_to_a_bound_and_says_so(
    tmp_path: Path, storage: str
) -> None:
    text = _fan_out(9, 7)  # 7 ** 9 = 40 million paths from a few hundred bytes
    assert len(text) < 2000
    bag = tmp_path / "b"
    with Writer(bag, version=9, storage_plugin=STORAGES[storage]) as w:
        w.add_connection("/fan", "my_msgs/msg/L0", msgdef=text, rihs01="RIHS01_" + "0" * 64)
        joints = w.add_connection("/joints", "sensor_msgs/msg/JointState", typestore=TS)
        from _support.bags import joint_state

        msg = joint_state(1, 1.0, 2.0)
        w.write(joints, 1, TS.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    with within(60):
        listed = {t.topic: t for t in inspect_bag(bag)}
    assert "fan out" in listed["/fan"].note
    assert len(listed["/fan"].fields) <= MAX_FIELDS_VISITED
    assert listed["/joints"].note == ""
    deep = "f0." * 8 + "f0.x"
    sensor = [BagSensor("vibration", "/fan", deep)]
    with within(60):  # a lookup through it walks one path; the topic has no messages
        assert list(read_bag_blocks(bag, sensor, inputs_per_action=1).blocks()) == []
    text = refused(
        lambda: list(
            read_bag_blocks(bag, [BagSensor("v", "/fan", "")], inputs_per_action=1).blocks()
        )
    )
    assert "give its field" in text


def test_inspect_prints_the_note(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "b"
    with Writer(bag, version=9, storage_plugin=STORAGES["mcap"]) as w:
        w.add_connection(
            "/fan", "my_msgs/msg/L0", msgdef=_fan_out(9, 7), rihs01="RIHS01_" + "0" * 64
        )
    with within(60):
        assert main(["inspect", str(bag)]) == 0
    assert "(listing stopped: the type's fields fan out too far)" in capsys.readouterr().out


# -------------------------------------------------------------- 6: invalid YAML
@pytest.mark.parametrize(
    ("old", "new", "where"),
    [
        ("rosbag2_bagfile_information:", "rosbag2_bagfile_information: [", ":"),
        ("  compression_format: ''", "\tcompression_format: ''", ":2:1:"),
    ],
)
def test_invalid_yaml_is_one_line_with_line_and_column(
    tmp_path: Path, old: str, new: str, where: str
) -> None:
    bag = write_bag(tmp_path / "b", ROWS[:20], "sqlite3")
    _edit_metadata(bag, old, new)
    text = refused(lambda: inspect_bag(bag))
    assert f"metadata.yaml{where}" in text
    assert "invalid YAML" in text
    assert text.split("metadata.yaml:")[1].split(":")[0].isdigit()  # a line number
