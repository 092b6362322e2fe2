"""Optuna studies for the tests: the toy search and a trial as a search records it."""

from __future__ import annotations

from typing import Any

import pytest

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
