"""Packaging: the test environment pinned (CI tools exactly, the rest by the lock), one version."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import write_lock  # noqa: E402


def _lock() -> dict[str, str]:
    return write_lock.pins((ROOT / "requirements" / "test-lock.txt").read_text().splitlines())


def test_the_ci_tools_are_pinned_exactly_and_as_in_the_lock() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    tools = project["optional-dependencies"]["test"]
    lock = _lock()
    for requirement in tools:
        name, sep, version = requirement.partition("==")
        assert sep, f"{requirement}: a CI tool must be pinned with =="
        assert lock[name.lower()] == version, name


def test_the_library_dependencies_stay_ranges_and_torch_leaves_the_sb3_extra() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert all("==" not in dep for dep in project["dependencies"])
    assert not any(dep.startswith("torch") for dep in project["optional-dependencies"]["sb3"])
    assert _lock()["torch"] == "2.13.0"


def test_the_lock_writer_reports_each_change() -> None:
    old = write_lock.pins(["a==1.0", "b==2.0", "# comment", "torch==2.13.0+cpu"])
    new = write_lock.pins(["a==1.1", "c==3.0", "torch==2.13.0"])
    assert write_lock.changes(old, new) == [
        "a: 1.0 -> 1.1",
        "b: 2.0 -> (removed)",
        "c: (none) -> 3.0",
    ]
    assert write_lock.changes(new, new) == []


def test_one_version_source_the_package_metadata() -> None:
    import importlib.metadata

    import sgreward

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert sgreward.__version__ == importlib.metadata.version("sgreward") == project["version"]
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert f"## [{project['version']}]" in changelog
