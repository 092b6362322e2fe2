"""Optuna studies for the tests: the toy search and a trial as a search records it."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import pytest

from _support import within as _within
from sgreward.errors import ConfigError
from sgreward.experiment.fidelity import RESULTS

optuna = pytest.importorskip("optuna")

TOY = """
[search]
trials = 2
seeds = 1
confirm_seeds = 1
confirm_top = 0
sampler_seed = 5

[settings]
trials = 4
max_steps = 20
probes = 2

[space]
delta_scope = ["run", "episode"]
"""


def our_trial(value: float = 0.5, scope: str = "run") -> Any:
    results = {k: {"seeds_holding": 1, "seeds": 1, "holds": True} for k in RESULTS}
    return optuna.trial.create_trial(
        params={"delta_scope": scope},
        distributions={
            "delta_scope": optuna.distributions.CategoricalDistribution(["run", "episode"])
        },
        value=value,
        user_attrs={"held": 8, "results": results},
    )


def within_loop(seconds: int) -> contextlib.AbstractContextManager[None]:
    """:func:`_support.within`, for a loop that might never end."""
    return _within(seconds, "a loop that never ends")


def write_file(tmp_path: Path, name: str, text: str) -> Path:
    """``text`` written to ``tmp_path / name``."""
    path = tmp_path / name
    path.write_text(text)
    return path


def refused_in_one_line(run: Any) -> str:
    """The one-line ConfigError message ``run()`` raises (within 120 s)."""
    with within_loop(120), pytest.raises(ConfigError) as info:
        run()
    text = str(info.value)
    assert "\n" not in text
    return text
