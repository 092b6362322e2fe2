"""The package's shape: no import cycles, modest modules, kernels that cannot go stale."""

from __future__ import annotations

import ast
import importlib
import re
from collections.abc import Iterator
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

    def walk(node: ast.AST) -> Iterator[ast.AST]:
        yield node
        for child in ast.iter_child_nodes(node):
            if not isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                yield from walk(child)  # imports inside functions run late, by design

    for node in tree.body:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        for sub in walk(node):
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


OLD_MODULES = (
    "wrappers",
    "vector",
    "reference",
    "testing.reference",
    "core.rbf",
    "core.svr",
    "core.svr_fit",
)
OLD_NAMES = (
    "DEFAULT_GAMMA_E", "ENGINES", "Integration", "Predictor", "SensorState", "combine",
    "magnitude", "no_input", "predictability",
)  # fmt: skip


@pytest.mark.parametrize("old", OLD_MODULES)
def test_the_deprecated_module_paths_are_gone(old: str) -> None:
    """0.4 removed 0.3's aliases (nothing was released; CHANGELOG.md lists the renames)."""
    assert not (PACKAGE / (old.replace(".", "/") + ".py")).exists()
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module(f"sgreward.{old}")


def test_the_deprecated_names_are_gone() -> None:
    for name in OLD_NAMES:
        with pytest.raises(AttributeError):
            getattr(sgreward, name)
    from sgreward.experiment import settings as exp_settings
    from sgreward.gym import reward

    assert not hasattr(exp_settings, "Readings")
    assert not hasattr(reward, "MODES")
    assert not hasattr(sgreward.RewardGenerator, "state_dict")
    for path in PACKAGE.rglob("*.py"):
        assert "DeprecationWarning" not in path.read_text(), path


def test_no_module_of_testing_is_imported_by_the_package():
    modules = _modules()
    offenders = []
    for name, path in modules.items():
        if name.startswith("sgreward.testing"):
            continue  # the package's testing aids themselves
        text = path.read_text()
        if re.search(r"^\s*(from|import) sgreward\.testing\b", text, re.M):
            offenders.append(name)
    assert offenders == []


_TABLE_HEADER = re.compile(r"^\[\[?[A-Za-z_][\w.]*\]\]?$")


def test_one_toml_writer():
    """Only sgreward._toml writes TOML: no other TOML library, no hand-written table."""
    writers = []
    for name, path in _modules().items():
        if name == "sgreward._toml":
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                mods = (
                    [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module]
                )
                if any(m and m.split(".")[0] in ("tomli_w", "tomlkit") for m in mods):
                    writers.append(f"{name} imports a TOML writer")
            text = node.value if isinstance(node, ast.Constant) else None
            if isinstance(text, str) and any(map(_TABLE_HEADER.match, text.splitlines()[:1])):
                writers.append(f"{name}: {text!r}")  # a table header, by hand
            if (
                isinstance(node, ast.FunctionDef)
                and node.name != "read_toml"
                and re.search(r"toml|dump_config", node.name)
                and "_toml.dumps" not in ast.unparse(node)
            ):
                writers.append(f"{name}.{node.name} does not use sgreward._toml")
    assert writers == []


#: Functions allowed over 120 lines: libsvm's solver (kept whole: a split must stay
#: bit-identical and within 3% of its speed, and its module is a kernel module).
LONG_FUNCTION_EXEMPTIONS = {
    "sgreward.core._svr_solver.solve_epsilon_svr",
}


def test_no_function_over_120_lines():
    long = []
    for name, path in _modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                size = (node.end_lineno or node.lineno) - node.lineno + 1
                if size > 120 and f"{name}.{node.name}" not in LONG_FUNCTION_EXEMPTIONS:
                    long.append(f"{name}.{node.name} ({size})")
    assert long == []


def test_public_api_is_generated_from_one_table_and_small():
    api = sgreward._API  # type: ignore[attr-defined]
    assert sgreward.__all__ == sorted(["__version__", *api])
    assert len(sgreward.__all__) <= 25
    for name in sgreward.__all__:
        assert getattr(sgreward, name) is not None
    # the names mypy sees are the table's
    tree = ast.parse((PACKAGE / "__init__.py").read_text())
    typed = {
        alias.asname or alias.name
        for node in tree.body
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
        for sub in ast.walk(node)
        if isinstance(sub, ast.ImportFrom)
        for alias in sub.names
    }
    assert typed == set(api)
