"""The package's shape: no import cycles, modest modules, kernels that cannot go stale."""

from __future__ import annotations

import ast
import importlib
import re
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


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _resolve(me: str, path: Path, level: int, module: str | None) -> str:
    """The absolute name of ``from <level dots><module> import ...`` in module ``me``."""
    if level == 0:
        return module or ""
    package = me.split(".") if path.name == "__init__.py" else me.split(".")[:-1]
    package = package[: len(package) - level + 1]
    return ".".join(package + ([module] if module else []))


def _kind(stack: list[ast.AST]) -> str:
    """Where an import sits: ``type`` (a TYPE_CHECKING block), ``func`` or ``top``."""
    if any(isinstance(s, ast.If) and "TYPE_CHECKING" in ast.unparse(s.test) for s in stack):
        return "type"
    if any(isinstance(s, ast.FunctionDef | ast.AsyncFunctionDef) for s in stack):
        return "func"
    return "top"


def _imports(me: str, path: Path, modules: dict[str, Path]) -> list[tuple[str, str, int, str]]:
    """Every import of the package's modules by ``me``: ``(target, name, line, kind)``.

    Walks the whole tree: module level, ``if TYPE_CHECKING:`` blocks, ``try:`` blocks and
    function bodies; relative imports are resolved, and ``from pkg import sub`` is an edge to
    the module ``pkg.sub``. A parent package's ``__init__`` running on import is not an edge.
    """
    out: list[tuple[str, str, int, str]] = []

    def owner(name: str) -> str:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name

    def visit(node: ast.AST, stack: list[ast.AST]) -> None:
        if isinstance(node, ast.Import):
            for alias in node.names:
                target = owner(alias.name)
                if target.startswith("sgreward"):
                    out.append((target, alias.name, node.lineno, _kind(stack)))
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(me, path, node.level, node.module)
            for alias in node.names:
                full = f"{base}.{alias.name}"
                target = full if full in modules else owner(base)
                if target.startswith("sgreward"):
                    out.append((target, alias.name, node.lineno, _kind(stack)))
        for child in ast.iter_child_nodes(node):
            visit(child, [*stack, node])

    visit(ast.parse(path.read_text()), [])
    return out


def _strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """The cycles of ``graph``: its strongly connected components of more than one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return found


def test_no_import_cycles_of_any_kind():
    """No cycle, counting TYPE_CHECKING blocks and imports inside functions."""
    modules = _modules()
    edges = {name: _imports(name, path, modules) for name, path in modules.items()}
    graph = {name: {e[0] for e in found} - {name} for name, found in edges.items()}
    cycles = _strongly_connected(graph)
    detail = [
        f"{a} -> {target} [{kind}] {modules[a].name}:{line}"
        for component in cycles
        for a in component
        for target, _, line, kind in edges[a]
        if target in component and target != a
    ]
    assert cycles == [], "\n".join(detail)


def test_no_cross_module_private_imports():
    """No module imports another module's ``_name``, nor a private module of another package.

    ``from sgreward.replay._rows import Row`` inside sgreward.replay is the pattern: private
    modules hold public names, imported only from their own package (``sgreward._x``, the
    foundation modules, from anywhere).
    """
    modules = _modules()
    found = []
    for me, path in modules.items():
        my_package = me if path.name == "__init__.py" else me.rpartition(".")[0]
        for target, name, line, _ in _imports(me, path, modules):
            where = f"{path.relative_to(PACKAGE.parent)}:{line}"
            if _private(name.rpartition(".")[2]) and target != me:
                found.append(f"{where} imports {name} from {target}")
            parts = target.split(".")
            for k, part in enumerate(parts[2:], start=2):  # sgreward.P._m: P's private module
                if _private(part):
                    owner_package = ".".join(parts[:k])
                    inside = my_package == owner_package or my_package.startswith(
                        owner_package + "."
                    )
                    if not inside:
                        found.append(f"{where} imports {target}, private to {owner_package}")
    assert found == [], "\n".join(found)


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
    # 0.4's implementation modules, private since (the old paths have no shim):
    "core.svr_solver",
    "core.svr_estimator",
    "core.rbf_kernel",
    "core.savefile",
    "calibration.blocks",
    "calibration.maxima",
    "calibration.tail",
    "calibration.thresholds",
    "replay.csv_text",
    "replay.bag_file",
    "replay.bag_schema",
    "replay.bag_stream",
    "experiment.paper",
    "experiment.plots",
    "experiment.record",
    "sweep.report",
    "sweep.taskfile",
    "engines.reference",
    "cli.calibrate",
    "cli.compile",
    "cli.evaluate",
    "cli.inspect",
    "cli.reproduce",
    "cli.search",
    "cli.sweep",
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
        source = path.read_text()
        tree = ast.parse(source)
        ours = "from sgreward._toml import dumps" in source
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
                and not (ours and re.search(r"(?<![\w.])dumps\(", ast.unparse(node)))
            ):
                writers.append(f"{name}.{node.name} does not use sgreward._toml")
    assert writers == []


#: Functions allowed over 120 lines: none (libsvm's solver was the last, split in 0.4).
LONG_FUNCTION_EXEMPTIONS: set[str] = set()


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


TESTS = Path(__file__).resolve().parent
#: Names of a tracker item, not of what a file tests.
TRACKER_NAMES = re.compile(r"issue|redesign|reliabil|campaign|rl_conventions|_\d+[_.]")
TEST_FOLDERS = {
    "core", "engines", "gym", "envs", "replay", "calibration", "experiment", "sweep", "cli",
    "fuzz", "e2e",
}  # fmt: skip


def test_test_layout():
    """Tests mirror the package; no file is named after a tracker item; slow is the e2e folder."""
    files = [
        p
        for p in TESTS.rglob("test_*.py")
        if not {"data", "_support"} & set(p.relative_to(TESTS).parts)
    ]
    names = [p.name for p in files]
    assert len(names) == len(set(names)), "test file basenames must be unique (no __init__.py)"
    for path in files:
        folder = path.relative_to(TESTS).parts[:-1]
        assert folder == () or (len(folder) == 1 and folder[0] in TEST_FOLDERS), path
        assert not TRACKER_NAMES.search(path.name), path
        if folder != ("e2e",):
            assert not re.search(r"pytest\.mark\.slow\b", path.read_text()), f"{path}: slow is e2e"
    assert [p.parent.name for p in TESTS.rglob("__init__.py")] == ["_support"]


#: The package's layers, lowest first: a module imports only from its own layer or below
#: (all kinds of import, as for the cycles). The first matching prefix places a module.
LAYERS: tuple[tuple[str, ...], ...] = (
    (
        "_types", "_jit", "errors", "_validation", "_toml", "_io", "_pool", "_progress",
        "_version", "_envs_registration",
    ),
    ("core", "registry"),
    ("config", "engines"),
    ("envs", "agents", "gym", "replay", "calibration", "manual", "testing"),
    ("experiment", "sb3"),
    ("sweep",),
    ("cli", "_warmup", "__main__", ""),
)  # fmt: skip


def _layer(module: str) -> int:
    rest = module.removeprefix("sgreward").removeprefix(".")
    head = rest.split(".")[0]
    for k, names in enumerate(LAYERS):
        if head in names:
            return k
    raise AssertionError(f"{module} is in no layer: place it in LAYERS")


def test_a_lower_layer_never_imports_a_higher_one():
    modules = _modules()
    found = [
        f"{path.relative_to(PACKAGE.parent)}:{line} ({kind}): {me} imports {target}"
        for me, path in modules.items()
        for target, _, line, kind in _imports(me, path, modules)
        if _layer(target) > _layer(me)
    ]
    assert found == [], "\n".join(found)
