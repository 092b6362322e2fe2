"""The examples run end to end (as scripts, at tiny budgets)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

import sgreward
import sgreward.envs
from _support import EXAMPLES, ROOT, load_example
from sgreward.envs.mujoco import SENSOR_NAMES

mujoco = pytest.importorskip("mujoco")
gym = pytest.importorskip("gymnasium")


def test_frozenlake_main_runs() -> None:
    cmd = [sys.executable, str(EXAMPLES / "frozenlake_sgr.py"), "--episodes", "20", "--agents", "2"]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=120).stdout
    assert "SGR (r_env + M*)" in out
    assert re.search(r"^\s+20\s+\d+%\s+\d+%$", out, re.M)


def test_r3_thresholds_main_prints_every_reading() -> None:
    cmd = [
        sys.executable,
        str(EXAMPLES / "r3_thresholds.py"),
        "--trials",
        "2",
        "--gamma-e",
        "0.0267",
    ]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=300).stdout
    assert "Eq. 15's sign change: M_E = 0.2231" in out
    rows = [line for line in out.splitlines() if " R3 " in line]
    assert [line.split()[:2] for line in rows] == [
        list(r) for r in load_example("r3_thresholds").READINGS
    ]
    assert all(line.endswith(("R3 holds", "R3 fails")) for line in rows)


def test_hopper_calibrates_trains_checkpoints_and_resumes(tmp_path: Path) -> None:
    """examples/hopper_sgr.py at a tiny budget: 2 SubprocVecEnv workers, 128 + 128 steps."""
    pytest.importorskip("mujoco")
    pytest.importorskip("stable_baselines3")
    example = load_example("hopper_sgr")
    example.main(
        ["--normal", "300", "--false-alarm", "0.05", "--steps", "128", "--envs", "2",
         "--n-steps", "32", "--out", str(tmp_path)]
    )  # fmt: skip
    assert (tmp_path / "ppo_128_steps.zip").is_file()
    assert (tmp_path / "ppo_vecnormalize_128_steps.pkl").is_file()
    assert sorted(p.name for p in (tmp_path / "ppo_sgr_128_steps").iterdir()) == [
        "generator_0.npz",
        "generator_1.npz",
    ]
    config = sgreward.load_config(tmp_path / "hopper.toml")
    assert [s.predictor.kind for s in config.sensors] == ["linear"] * 4


def test_the_ant_demo_at_a_tiny_budget_writes_its_table(tmp_path):
    """``make demo-ant`` end to end (walker, calibration from its log, the three rewards,
    evaluation, the danger table, the figure), at a budget of one PPO rollout per run."""
    pytest.importorskip("stable_baselines3")
    import json
    import subprocess
    import sys

    demo = ROOT / "examples" / "ant_sgr.py"
    args = [
        "--timesteps",
        "2048",
        "--seeds",
        "1",
        "--jobs",
        "1",
        "--log-actions",
        "400",
        "--false-alarm",
        "0.1",
        "--eval-episodes",
        "1",
        "--eval-steps",
        "40",
        "--no-gif",
    ]
    subprocess.run(
        [sys.executable, str(demo), *args, "--out", str(tmp_path)], check=True, capture_output=True
    )
    demo_json = json.loads((tmp_path / "ant-demo.json").read_text())
    assert set(demo_json["rewards"]) == {"forward+sgr", "forward", "ant-v5"}
    for row in demo_json["rewards"].values():
        assert {"speed_mps", "fall_share", "flips", "seeds", "steps"} <= set(row)
        assert (row["steps"], row["seeds"], row["length"]) == (2048, 1, 40)
        assert 0.0 <= row["fall_share"] <= 1.0
        assert set(row["sgr_active"]) == set(SENSOR_NAMES)
    table = demo_json["danger_table"]
    assert set(table) == {"walking", "fallen", "flipped", "joint limit"}
    assert table["flipped"]["actions"] > 0  # the upside-down starts
    assert (tmp_path / "ant_sgr.png").stat().st_size > 10_000
    assert (tmp_path / "ant.toml").exists()
