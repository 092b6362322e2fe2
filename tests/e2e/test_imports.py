"""What `import sgreward` imports and registers, in a fresh interpreter."""

from __future__ import annotations

import subprocess
import sys


def test_import_sgreward_registers_the_envs_without_mujoco_or_torch():
    code = (
        "import sys, sgreward, gymnasium\n"
        "print(sorted(m for m in ('mujoco', 'torch', 'sgreward.envs.mujoco', "
        "'sgreward.envs.path_grid') if m in sys.modules))\n"
        "print('sgreward/PathGrid-v0' in gymnasium.registry, "
        "'sgreward/SensorAnt-v0' in gymnasium.registry)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split("\n")
    assert out[0] == "[]"
    assert out[1] == "True True"


def test_sb3_not_imported_by_sgreward() -> None:
    code = (
        "import sys, sgreward, sgreward.gym.reward, sgreward.gym.vector, sgreward.replay, "
        "sgreward.envs, sgreward.cli; "
        "print(sorted(m for m in ('stable_baselines3', 'torch') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert out.stdout.strip() == "[]"
