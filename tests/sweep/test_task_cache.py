"""Cached sweep and search tasks never outlive the code that computed them.

A task's key hashes every source file of the package (sgreward.sweep._taskfile's
``package_digest``), so a change to any module, not only a compiled kernel's, gives
new keys: the cache misses and the task runs again.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import sgreward
from _support.cli_files import ONE_TASK_SWEEP as SWEEP
from sgreward.sweep import load_sweep, run_sweep
from sgreward.sweep._taskfile import package_digest

PACKAGE = Path(sgreward.__file__).resolve().parent


def _copy(tmp_path: Path, name: str) -> Path:
    root = tmp_path / name
    shutil.copytree(PACKAGE, root / "sgreward", ignore=shutil.ignore_patterns("__pycache__"))
    return root


def _change_runner(root: Path) -> None:
    """Change what a non-kernel module does (the experiment runner's bookkeeping)."""
    runner = root / "sgreward" / "experiment" / "runner.py"
    runner.write_text(runner.read_text() + "\n\nCHANGED_BEHAVIOUR = True\n")


def test_a_change_to_a_module_that_is_no_kernel_changes_the_package_digest(
    tmp_path: Path,
) -> None:
    same = _copy(tmp_path, "same") / "sgreward"
    changed = _copy(tmp_path, "changed") / "sgreward"
    _change_runner(changed.parent)
    assert package_digest(str(same)) == package_digest(str(PACKAGE))  # content, not place
    assert package_digest(str(changed)) != package_digest(str(PACKAGE))
    (same / "envs" / "maps" / "paper.txt").write_text("S . G\n")  # a map is a source too
    assert package_digest(str(same)) != package_digest(str(PACKAGE))


def test_run_sweep_reruns_a_task_whose_code_digest_changed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(SWEEP)
    spec = load_sweep(sweep)
    out = tmp_path / "out"
    assert run_sweep(spec, out, jobs=1, progress=False).ran == 1
    assert run_sweep(spec, out, jobs=1, progress=False).ran == 0  # cached
    import sgreward.sweep.run as run_module

    monkeypatch.setattr(run_module, "package_digest", lambda: "other code")
    assert run_sweep(spec, out, jobs=1, progress=False, allow_changed=True).ran == 1
