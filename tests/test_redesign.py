"""Issue 23: one registry per concept, one TOML writer, one parse, names that are checked."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sgreward import ConfigError, RewardGenerator, SensorSpec, dump_config, paper_config, registry
from sgreward.cli import main
from sgreward.config import config_from_dict
from sgreward.engines import SGRGenerator, make_generator
from sgreward.experiment.settings import (
    Interpretation,
    experiment_config,
    readings_from_dict,
    readings_toml,
)

# --- names ------------------------------------------------------------------------------


def test_a_sensor_named_with_a_newline_is_refused_clearly_in_a_config():
    raw = tomllib.loads(dump_config(paper_config()))
    raw["sensor"][0]["name"] = "a\nb"
    with pytest.raises(ConfigError, match=r"sensor 'a\\nb': name 'a\\nb' must be printable"):
        config_from_dict(raw)


def test_a_sensor_named_with_a_newline_is_refused_by_the_generator():
    spec = dataclasses.replace(paper_config().sensors[0], name="x")
    bad = SensorSpec.__new__(SensorSpec)
    for f in dataclasses.fields(SensorSpec):
        object.__setattr__(bad, f.name, getattr(spec, f.name))
    object.__setattr__(bad, "name", "a\nb")
    with pytest.raises(ConfigError, match=r"'a\\nb' must be printable text") as info:
        RewardGenerator([bad])
    assert "'\\n' at position 1" in str(info.value)


# --- one TOML writer: what the package writes reads back equal -----------------------

_names = st.text(st.characters(blacklist_categories=("Cs",)), min_size=1, max_size=12).filter(
    lambda s: s.isprintable() and s.strip()
)
_floats = st.floats(min_value=0.001, max_value=1e3, allow_nan=False)


@st.composite
def _configs(draw):  # type: ignore[no-untyped-def]
    base = paper_config()
    names = draw(st.lists(_names, min_size=1, max_size=3, unique=True))
    sensors = []
    for i, name in enumerate(names):
        spec = base.sensors[i % len(base.sensors)]
        sensors.append(dataclasses.replace(spec, name=name, s=draw(_floats), k=draw(_floats)))
    rho = draw(st.floats(min_value=1e-3, max_value=1e3))
    return base.replace(
        sensors=tuple(sensors),
        gamma_e=draw(st.floats(min_value=1e-6, max_value=1.0, exclude_min=False)),
        integration=draw(st.sampled_from(registry.BUILTIN_INTEGRATIONS)),
        logarithmic=dataclasses.replace(base.logarithmic, rho=rho),
        delta_update=draw(st.sampled_from(("input", "action"))),
    )


@settings(max_examples=60, deadline=None)
@given(_configs(), st.sampled_from(("paper", "minimal", 'odd "name"\\.txt', "ü map")))
def test_every_config_the_package_writes_reads_back_equal(config, map_name):
    assert config_from_dict(tomllib.loads(dump_config(config))) == config
    readings = Interpretation(map=map_name, truncation="terminal")
    assert readings_from_dict(tomllib.loads(readings_toml(readings))["experiment"]) == readings
    # the results folder's config.toml: both in one document
    doc = tomllib.loads(dump_config(config) + "\n" + readings_toml(readings))
    assert config_from_dict(doc) == config
    assert readings_from_dict(doc["experiment"]) == readings


def test_experiment_config_parses_the_file_once(tmp_path, monkeypatch):
    path = tmp_path / "c.toml"
    path.write_text(dump_config(paper_config()) + "\n" + readings_toml(Interpretation(map="x")))
    import sgreward.config as config_module

    calls = []
    real = config_module.read_toml
    monkeypatch.setattr(config_module, "read_toml", lambda p: calls.append(p) or real(p))
    config, readings = experiment_config(path)
    assert len(calls) == 1
    assert config == paper_config()
    assert readings.map == "x"


def test_the_default_readings_are_the_shipped_paper_toml_ones():
    _, shipped = experiment_config()
    assert Interpretation() == shipped
    assert readings_from_dict(None) == shipped  # a config without an [experiment] table


def test_the_engines_satisfy_the_protocol():
    for engine in ("fast", "reference"):
        assert isinstance(make_generator(paper_config(), engine=engine), SGRGenerator)
    assert not isinstance(paper_config(), SGRGenerator)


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
