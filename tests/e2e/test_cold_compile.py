"""Cold numba caches: an edited kernel is recompiled, the compile is announced, and only the
predictor kinds used are compiled."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import sgreward
from _support.cli_files import ONE_TASK_SWEEP as SWEEP
from sgreward.sweep import load_sweep
from sgreward.sweep.run import _cell_tasks

PACKAGE = Path(sgreward.__file__).resolve().parent


_PROBE = """
import numpy as np
from sgreward import RewardGenerator, paper_config
from sgreward.agents.qlearning import QLearningAgent
from sgreward.envs.path_grid import PathGridEnv
from sgreward.experiment.compiled import train_sgr_compiled

env = PathGridEnv(max_steps=30)
env.reset(seed=0)
gen = RewardGenerator.from_config(paper_config())
agent = QLearningAgent(63, 4, np.random.default_rng(0))
_, returns = train_sgr_compiled(env, gen, agent, np.full(3, 0.5))
print(repr(float(returns.sum())))
"""


def test_an_edited_kernel_reaches_the_compiled_loop(tmp_path):
    """Change Eq. 12 in a copy of the package: the compiled loop must run the new equation.

    numba alone would keep the loop's cached machine code, built with the old Eq. 12
    (its cache follows the loop's own file only); sgreward's cache key hashes every
    kernel module (``sgreward._jit``). The copy takes the package's numba cache with it
    (numba stamps a cache by its source file's content), so its first run loads the old
    machine code where the suite's warm-up built it, and only the edited run compiles.
    """
    src = tmp_path / "src"
    shutil.copytree(PACKAGE, src / "sgreward", ignore=shutil.ignore_patterns("*.pyc"))
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(src)  # the copy's cache is its own __pycache__ folders

    def run() -> str:
        out = subprocess.run(
            [sys.executable, "-c", _PROBE], capture_output=True, text=True, env=env, check=True
        )
        return out.stdout.strip()

    before = run()
    sensor = src / "sgreward" / "core" / "sensor.py"
    text = sensor.read_text()
    eq12 = "m_e = m_e + gamma_e * (e - m_e)  # Eq. 12"
    assert eq12 in text
    sensor.write_text(text.replace(eq12, "m_e = m_e + 0.5 * gamma_e * (e - m_e)  # Eq. 12"))
    assert run() != before
    sensor.write_text(text)  # the old sources again: the old machine code, the old result
    assert run() == before


def test_a_cold_numba_cache_announces_the_compile_first(tmp_path):
    """The notice comes first and once (a last-value config: the fewest kernels, 11 s)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    code = (
        "import numpy as np, sgreward\n"
        "config = sgreward.paper_config().with_predictor(kind='last')\n"
        "g = sgreward.RewardGenerator.from_config(config)\n"
        "g.evaluate_action(np.ones((3, 3)))\n"
        "print('evaluated', flush=True)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=900
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr.startswith("sgreward: compiling the numba kernels")
    assert done.stderr.count("compiling the numba kernels") == 1


_KINDS_COMPILED = """
import numpy as np, sgreward
from sgreward.core import _svr_solver as svr_solver, linear_solver
cfg = sgreward.paper_config()
cfg = cfg.with_predictor(kind="{kind}")
gen = sgreward.RewardGenerator.from_config(cfg)
for k in range(4):
    gen.evaluate_action(np.column_stack([2.0 + 0.1 * np.sin(np.arange(30) + k),
                                         np.full(30, 20.0), np.zeros(30)]))
print(len(svr_solver.solve_epsilon_svr.signatures), len(linear_solver._solve.signatures))
"""


@pytest.mark.parametrize(("kind", "expected"), [("svr", "1 0"), ("linear", "0 1")])
def test_a_generator_compiles_only_the_predictor_kinds_it_uses(kind, expected, tmp_path):
    """Issue 22's cold start: the paper's SVR config never compiles the linear fit, and a
    linear config never the SVR solver (a fresh process on an empty numba cache)."""
    import os
    import subprocess
    import sys

    code = _KINDS_COMPILED.format(kind=kind)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    assert out.stdout.split("\n")[-2] == expected


#: Prints the key of the sweep's one task, computed by the package on PYTHONPATH.
KEY = """
import json, sys
import sgreward
from sgreward.sweep import load_sweep
from sgreward.sweep.run import _cell_tasks
spec = load_sweep(sys.argv[1])
print(json.dumps([sgreward.__file__, _cell_tasks(spec.cells[0], spec.seeds)[0].key]))
"""


def _copy(tmp_path: Path, name: str) -> Path:
    root = tmp_path / name
    shutil.copytree(PACKAGE, root / "sgreward", ignore=shutil.ignore_patterns("__pycache__"))
    return root


def _key(root: Path, sweep: Path) -> str:
    env = {**os.environ, "PYTHONPATH": str(root), "NUMBA_CACHE_DIR": str(root / ".numba")}
    done = subprocess.run(
        [sys.executable, "-c", KEY, str(sweep)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    where, key = json.loads(done.stdout.strip().splitlines()[-1])
    assert Path(where).resolve().is_relative_to(root.resolve())  # the copy was imported
    return str(key)


def _change_runner(root: Path) -> None:
    """Change what a non-kernel module does (the experiment runner's bookkeeping)."""
    runner = root / "sgreward" / "experiment" / "runner.py"
    runner.write_text(runner.read_text() + "\n\nCHANGED_BEHAVIOUR = True\n")


def test_the_task_cache_misses_when_a_non_kernel_module_changes(tmp_path: Path) -> None:
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(SWEEP)
    here = _cell_tasks(load_sweep(sweep).cells[0], (0,))[0].key
    untouched = _copy(tmp_path, "untouched")
    assert _key(untouched, sweep) == here  # a copy of the same code: the same task
    changed = _copy(tmp_path, "changed")
    _change_runner(changed)
    assert _key(changed, sweep) != here  # its cached result would not be found
