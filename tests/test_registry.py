"""Issue 23: one registry per concept, one TOML writer, one parse, names that are checked."""

from __future__ import annotations

import csv
import json
import math
import tomllib
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

from sgreward import dump_config, paper_config, registry
from sgreward.cli import main
from sgreward.config import config_from_dict
from sgreward.engines import make_generator

# --- names ------------------------------------------------------------------------------


# --- one TOML writer: what the package writes reads back equal -----------------------


# --- a third integration touches its module and one registry line -----------------------


@dataclass(frozen=True)
class MinimumIntegration:
    """A toy method: the lowest active evaluation, shifted to [-1, 0]."""

    shift: float = 1.0
    name: ClassVar[str] = "minimum"

    def __call__(self, evaluations, active=None):  # type: ignore[no-untyped-def]
        ev = np.asarray(evaluations, dtype=float)
        mask = ev != 0.5 if active is None else np.asarray(active)
        masked = np.where(mask, ev, np.inf)
        low = masked.min(axis=-1)
        return np.where(np.isfinite(low), low - self.shift, 0.0)


@pytest.fixture
def toy_integration():
    registry.register_integration(MinimumIntegration)
    yield MinimumIntegration
    registry.INTEGRATIONS.pop("minimum")


def test_a_registered_integration_runs_through_the_cli(toy_integration, tmp_path, capsys):
    config = paper_config().replace(
        integration="minimum", extra_integrations=(MinimumIntegration(shift=0.5),)
    )
    cfg = tmp_path / "toy.toml"
    cfg.write_text(dump_config(config))
    assert config_from_dict(tomllib.loads(cfg.read_text())) == config
    log = tmp_path / "log.csv"
    rng = np.random.default_rng(0)
    with log.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(config.sensor_names)
        for _ in range(40):
            w.writerow([f"{v:.3f}" for v in rng.uniform(0, [10, 100, 1])])
    out = tmp_path / "out"
    args = ["evaluate", str(log), "--config", str(cfg), "--inputs-per-action", "10"]
    assert main([*args, "--out", str(out), "--no-plot"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["actions"] == 4
    assert (
        main([*args, "--out", str(tmp_path / "o2"), "--no-plot", "--integration", "minimum"]) == 0
    )
    gen = make_generator(config)
    result = gen.evaluate_action(rng.uniform(0, [10, 100, 1], size=(10, 3)))
    assert isinstance(gen.integration, MinimumIntegration)
    assert -0.5 <= result.reward <= 0.5
    assert math.isfinite(result.reward)
    capsys.readouterr()
