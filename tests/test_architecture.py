"""The package's shape: no import cycles, modest modules, kernels that cannot go stale."""

from __future__ import annotations

import ast
import importlib
import os
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

import sgreward
from sgreward._jit import KERNEL_MODULES

PACKAGE = Path(sgreward.__file__).resolve().parent


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _runtime_imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """Modules of the package imported at module level (``TYPE_CHECKING`` blocks excluded)."""
    tree = ast.parse(path.read_text())
    found: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        for sub in ast.walk(node):
            if isinstance(sub, ast.FunctionDef | ast.AsyncFunctionDef):
                continue  # imports inside functions run late, by design
            names: list[str] = []
            if isinstance(sub, ast.Import):
                names = [alias.name for alias in sub.names]
            elif isinstance(sub, ast.ImportFrom) and sub.module and sub.level == 0:
                names = [f"{sub.module}.{alias.name}" for alias in sub.names] + [sub.module]
            for name in names:
                while name and name not in modules:
                    name = name.rpartition(".")[0]
                if name.startswith("sgreward"):
                    found.add(name)
    return found


def test_no_import_cycles():
    modules = _modules()
    graph = {name: _runtime_imports(path, modules) - {name} for name, path in modules.items()}
    state: dict[str, int] = {}
    cycles = []

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                cycles.append([*stack[stack.index(nxt) :], nxt])
            elif nxt not in state:
                visit(nxt, [*stack, nxt])
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])
    assert cycles == [], cycles


def test_modules_are_at_most_500_lines():
    long = {
        name: n
        for name, path in _modules().items()
        if (n := len(path.read_text().splitlines())) > 500
    }
    assert long == {}


def test_every_kernel_module_is_in_the_cache_key():
    using = {
        str(path.relative_to(PACKAGE))
        for path in PACKAGE.rglob("*.py")
        if re.search(r"^@jit\b", path.read_text(), re.M)
    }
    assert using <= set(KERNEL_MODULES), using - set(KERNEL_MODULES)
    for name in KERNEL_MODULES:
        assert (PACKAGE / name).exists(), name


def test_one_array_alias_and_no_matplotlib_backend_switch():
    for path in PACKAGE.rglob("*.py"):
        text = path.read_text()
        if path.name != "_types.py":
            assert not re.search(r"^FloatArray = ", text, re.M), path
        assert "matplotlib.use(" not in text, path


@pytest.mark.parametrize(
    ("old", "new"),
    [("wrappers", "gym.reward"), ("vector", "gym.vector"), ("reference", "testing.reference")],
)
def test_old_module_paths_still_work_with_a_deprecation_warning(old, new):
    sys.modules.pop(f"sgreward.{old}", None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        shim = importlib.import_module(f"sgreward.{old}")
    assert any(issubclass(w.category, DeprecationWarning) for w in caught)
    target = importlib.import_module(f"sgreward.{new}")
    for name in target.__all__:
        assert getattr(shim, name) is getattr(target, name)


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
    kernel module (``sgreward._jit``).
    """
    src = tmp_path / "src"
    shutil.copytree(PACKAGE, src / "sgreward", ignore=shutil.ignore_patterns("__pycache__"))
    env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run() -> str:
        out = subprocess.run(
            [sys.executable, "-c", _PROBE], capture_output=True, text=True, env=env, check=True
        )
        return out.stdout.strip()

    before = run()
    assert run() == before  # from the cache, the same
    sensor = src / "sgreward" / "core" / "sensor.py"
    text = sensor.read_text()
    eq12 = "m_e = m_e + gamma_e * (e - m_e)  # Eq. 12"
    assert eq12 in text
    sensor.write_text(text.replace(eq12, "m_e = m_e + 0.5 * gamma_e * (e - m_e)  # Eq. 12"))
    assert run() != before
