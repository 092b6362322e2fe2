"""Replaying a bag takes flat memory in the bag's size (subprocesses)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

rosbags = pytest.importorskip("rosbags")


# ---------------------------------------------------------------------- memory
_WRITE = """
import struct, sys
from pathlib import Path
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
ts = get_typestore(Stores.ROS2_HUMBLE)
n, storage = int(sys.argv[2]), sys.argv[3]
plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
with Writer(Path(sys.argv[1]), version=9, storage_plugin=plugin) as w:
    c = w.add_connection("/vibration", "std_msgs/msg/Float64", typestore=ts)
    for k in range(n):
        v = 2.0 + 0.5 * ((k * 7919) % 1000) / 1000.0
        w.write(c, 10**18 + k * 10**7, b"\\x00\\x01\\x00\\x00" + struct.pack("<d", v))
"""


_MEASURE = """
import resource, sys
from sgreward import RewardGenerator, SensorSpec, PredictorSpec
from sgreward.replay.bag import BagSensor, evaluate_bag
spec = SensorSpec("vibration", 0.0, 10.0, delta0=2.0, predictor=PredictorSpec(kind="linear"))
gen = RewardGenerator([spec])
replay = evaluate_bag(sys.argv[1], gen, [BagSensor("vibration", "/vibration", "data")],
                      inputs_per_action=100)
n = sum(r.n_inputs for r in replay)
print(n, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_memory_is_flat_in_the_bags_size(tmp_path: Path, storage: str) -> None:
    """Peak RSS evaluating 10^6 messages is within 50 MB of 10^4 (each in a fresh process)."""
    peaks = {}
    for n in (10_000, 1_000_000):
        bag = tmp_path / f"bag{n}"
        subprocess.run(
            [sys.executable, "-c", textwrap.dedent(_WRITE), str(bag), str(n), storage],
            check=True,
        )
        out = subprocess.run(
            [sys.executable, "-c", textwrap.dedent(_MEASURE), str(bag)],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.split()
        assert int(out[0]) == n
        peaks[n] = int(out[1]) / 1024  # MB (ru_maxrss is in kB on Linux)
    print(storage, peaks)
    assert peaks[1_000_000] - peaks[10_000] < 50, peaks
