"""ROS 2 bags for the tests, written by rosbags' own writer (both storages)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from sgreward import dump_config, paper_config

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from sgreward.replay.bag import (  # noqa: E402
    BagSensor,
)

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types
NAMES = ("vibration", "temperature", "collision")
STORAGES = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}
START = 1_700_000_000_000_000_000
STEP = 20_000_000  # 50 Hz
STAMPED = [
    BagSensor("vibration", "/joints", "position[0]"),
    BagSensor("temperature", "/imu", "linear_acceleration.z"),
    BagSensor("collision", "/joints", "effort[1]"),
]
UNSTAMPED = [
    BagSensor("vibration", "/joints", "position[0]"),
    BagSensor("temperature", "/temp", ""),  # std_msgs/Float64: its only number
    BagSensor("collision", "/joints", "effort[1]"),
]


def header(ns: int) -> object:
    stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    return T["std_msgs/msg/Header"](stamp=stamp, frame_id="base")


def joint_state(ns: int, position: float, effort: float) -> object:
    return T["sensor_msgs/msg/JointState"](
        header=header(ns),
        name=["hip", "knee"],
        position=np.array([position, 0.0]),
        velocity=np.array([], dtype=np.float64),
        effort=np.array([0.0, effort]),
    )


def imu(ns: int, z: float) -> object:
    v = T["geometry_msgs/msg/Vector3"]
    q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    cov = np.zeros(9)
    return T["sensor_msgs/msg/Imu"](
        header=header(ns),
        orientation=q,
        orientation_covariance=cov,
        angular_velocity=v(x=0.0, y=0.0, z=0.0),
        angular_velocity_covariance=cov,
        linear_acceleration=v(x=0.0, y=0.0, z=z),
        linear_acceleration_covariance=cov,
    )


def write_bag(
    path: Path,
    rows: np.ndarray,
    storage: str = "sqlite3",
    stamped: bool = True,
    labels: list[str] | None = None,
    stamps: list[int] | None = None,
) -> Path:
    """One /joints message per row (the clock), the temperature on /imu or /temp before it.

    ``stamps`` are the header stamps (default: the receive times, 50 Hz).
    """
    with Writer(path, version=9, storage_plugin=STORAGES[storage]) as w:
        joints = w.add_connection("/joints", "sensor_msgs/msg/JointState", typestore=TS)
        other = (
            w.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=TS)
            if stamped
            else w.add_connection("/temp", "std_msgs/msg/Float64", typestore=TS)
        )
        action = w.add_connection("/action", "std_msgs/msg/String", typestore=TS)
        previous = None
        for k, (vib, temp, col) in enumerate(rows):
            ns = START + k * STEP
            stamp = ns if stamps is None else stamps[k]
            if labels is not None and labels[k] != previous:
                msg = T["std_msgs/msg/String"](data=labels[k])
                w.write(action, ns - 2000, TS.serialize_cdr(msg, msg.__msgtype__))
                previous = labels[k]
            msg = imu(stamp - 1000, temp) if stamped else T["std_msgs/msg/Float64"](data=temp)
            w.write(other, ns - 1000, TS.serialize_cdr(msg, msg.__msgtype__))
            msg = joint_state(stamp, vib, col)
            w.write(joints, ns, TS.serialize_cdr(msg, msg.__msgtype__))
    return path


def bag_config() -> str:
    """The paper's config, each sensor with a topic and a field (TOML text)."""
    config = paper_config()
    fields = {s.name: s for s in STAMPED}
    sensors = tuple(
        dataclasses.replace(s, topic=fields[s.name].topic, field=fields[s.name].field)
        for s in config.sensors
    )
    return dump_config(config.replace(sensors=sensors))
