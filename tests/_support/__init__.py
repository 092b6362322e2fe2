"""Helpers shared by the test files (``from _support import ...``).

``tests/`` is on ``sys.path`` through ``tests/conftest.py`` (pytest's prepend import mode), so
every test file, in any folder, imports these the same way.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import signal
import sys
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

import sgreward

#: The repository's root, and the test data folder.
ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"


def assert_state_equal(a: Any, b: Any, path: str = "state") -> None:
    """Deep equality of nested dicts, arrays and plain objects (predictors)."""
    if isinstance(a, dict):
        assert isinstance(b, dict), path
        assert a.keys() == b.keys(), path
        for key in a:
            assert_state_equal(a[key], b[key], f"{path}.{key}")
    elif isinstance(a, tuple | list):
        assert type(a) is type(b), path
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_state_equal(x, y, f"{path}[{i}]")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), path
        assert a.shape == b.shape, path
        assert np.array_equal(a, b, equal_nan=True), path
    elif hasattr(a, "__dict__") and not isinstance(a, type):
        assert type(a) is type(b), path
        assert_state_equal(vars(a), vars(b), path)
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


def random_blocks(
    rng: np.random.Generator, n_actions: int, n_inputs: int = 100
) -> list[np.ndarray]:
    """Blocks like the paper's: two halves of piecewise levels, noise, occasional zeros."""
    blocks = []
    for _ in range(n_actions):
        half = n_inputs // 2
        vib = np.concatenate(
            [
                rng.choice([2.0, 8.0]) + 0.5 * rng.uniform(-1, 1, half),
                rng.choice([2.0, 8.0]) + 0.5 * rng.uniform(-1, 1, n_inputs - half),
            ]
        )
        temp = np.concatenate(
            [
                np.full(half, rng.choice([20.0, 70.0])),
                np.full(n_inputs - half, rng.choice([20.0, 70.0])),
            ]
        )
        coll = np.zeros(n_inputs)
        if rng.random() < 0.3:
            coll[half:] = 1.0
        if rng.random() < 0.2:  # a dropped-out vibration sensor reads 0
            vib[rng.integers(0, n_inputs) :] = 0.0
        blocks.append(np.column_stack([vib, temp, coll]))
    return blocks


#: The examples folder (scripts loaded as modules by :func:`load_example`).
EXAMPLES = ROOT / "examples"


def load_example(name: str) -> ModuleType:
    """``examples/<name>.py`` as a module (registered in ``sys.modules`` under ``name``)."""
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def linear_base() -> sgreward.SGRConfig:
    """The paper's config with the cheap linear predictor (its default settings), for tests
    of many actions."""
    base = sgreward.paper_config()
    sensors = tuple(
        dataclasses.replace(s, predictor=sgreward.PredictorSpec(kind="linear"))
        for s in base.sensors
    )
    return base.replace(sensors=sensors)


@contextlib.contextmanager
def within(seconds: int, what: str = "a hang") -> Iterator[None]:
    """Fail (instead of hanging the suite) if the block takes longer than ``seconds``."""

    def expire(signum: int, frame: Any) -> None:
        raise AssertionError(f"still running after {seconds} s ({what})")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
