"""The suite's hooks and fixtures: Hypothesis profiles, the slow marker, the warm-up.

Profiles (select with ``HYPOTHESIS_PROFILE=dev``): ``ci``, the default, is deterministic
(``derandomize=True``: the same examples on every run and machine, no example database,
no deadline, since a first example may include numba compiling); ``dev`` draws more and
random examples to hunt for new counterexamples. The numba kernels are compiled once
before any test runs (:func:`pytest_sessionstart`), so no test's time includes compiling.

Tests mirror the package (``tests/core``, ``tests/gym``, ...); every test under ``tests/e2e``
(subprocesses, cold compiles, kill-and-resume, the wheel) is marked ``slow`` by
:func:`pytest_collection_modifyitems`, and only those: ``make test-fast`` skips the folder.
Shared helpers live in ``tests/_support`` (``from _support import ...``).
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, settings

import sgreward

settings.register_profile(
    "ci",
    derandomize=True,
    database=None,
    deadline=None,
    max_examples=100,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", deadline=None, max_examples=1000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


TESTS = Path(__file__).resolve().parent
E2E = TESTS / "e2e"

# tests/ is on sys.path (pytest's prepend mode puts a root conftest's folder there), so a
# folder of it would be found as a namespace package by a library probing for a package that
# is not installed: SB3 probes for the old ``gym``, and tests/gym is the suite's folder of
# sgreward.gym. Outside the suite that import fails; make it fail here too.
_gym = importlib.util.find_spec("gym")
if (
    _gym is not None
    and _gym.origin is None
    and _gym.submodule_search_locations is not None
    and all(Path(p).resolve().parent == TESTS for p in _gym.submodule_search_locations)
):
    sys.modules["gym"] = None  # type: ignore[assignment]


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark every test under tests/e2e ``slow`` (the folder is the marker)."""
    for item in items:
        if E2E in item.path.parents:
            item.add_marker(pytest.mark.slow)


def pytest_terminal_summary(terminalreporter: Any) -> None:
    """Print the fuzz suite's case count (tests/fuzz/test_fuzz.py), when it ran."""
    fuzz = sys.modules.get("test_fuzz")
    counts = getattr(fuzz, "COUNTS", None)
    if counts:
        detail = ", ".join(f"{k}: {v}" for k, v in counts.items())
        terminalreporter.write_line(f"fuzz suite: {sum(counts.values())} cases ({detail})")


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile (or load from numba's cache) every kernel the tests call, before any test.

    Under pytest-xdist the controller does it before the workers start, and a worker
    loads only the kernels its tests call, when they call them (from the cache the
    controller filled): loading all of them in every worker took 3-4 s each.
    """
    if os.environ.get("PYTEST_XDIST_WORKER") is not None:
        return
    from sgreward._warmup import warm_up

    warm_up()


@pytest.fixture(autouse=True, scope="session")
def _sb3_logs_in_the_sessions_tmp(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Keep SB3's logger folders out of /tmp.

    SB3 makes a folder ``tempdir/SB3-<time>`` at every ``learn()`` without a logger of its
    own (``$SB3_LOGDIR`` overrides it); subprocesses of the tests inherit the variable.
    """
    os.environ.setdefault("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3")))


@pytest.fixture
def paper_config() -> sgreward.SGRConfig:
    return sgreward.paper_config()
