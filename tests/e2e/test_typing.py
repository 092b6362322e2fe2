"""User code type-checks against the public API under mypy --strict (runs mypy)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from _support import ROOT

USER_CODE = """\
import numpy as np

import sgreward
from sgreward import RewardGenerator, WeightedAverageIntegration, paper_config
from sgreward.envs import PathGridEnv, named_map
from sgreward.experiment import ExperimentSettings, run_experiment
from sgreward.gym import SGRReward, SGRVectorReward
from sgreward.replay import LogReplay, evaluate_log
from sgreward.sweep import load_sweep, run_sweep

gen: RewardGenerator = RewardGenerator(paper_config().sensors, WeightedAverageIntegration())
reward: float = gen.evaluate_action(np.zeros((100, 3))).reward
other: sgreward.SGRGenerator = sgreward.make_generator(sgreward.load_config("c.toml"))
names = [PathGridEnv, named_map, ExperimentSettings, run_experiment, SGRReward]
names += [SGRVectorReward, LogReplay, evaluate_log, load_sweep, run_sweep]
"""


def test_user_code_type_checks_against_the_public_api_under_mypy_strict(tmp_path):
    """py.typed is a promise: the names a user imports are visible to mypy --strict (the
    top-level ones are generated at run time, so they are re-exported as ``X as X``)."""
    pytest.importorskip("mypy")
    user = tmp_path / "user.py"
    user.write_text(USER_CODE)
    # The project's mypy settings and cache (`make typecheck` fills it first in `make test`),
    # in a subprocess: mypy raises the interpreter's recursion limit, which other tests need.
    config, cache = str(ROOT / "pyproject.toml"), str(ROOT / ".mypy_cache")
    cmd = [sys.executable, "-m", "mypy", "--config-file", config, "--cache-dir", cache, str(user)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stdout + done.stderr
