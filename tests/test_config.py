"""TOML configs: the shipped paper config, round trips, and one error per malformed field."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sgreward
import sgreward.envs
from sgreward import (
    ConfigError,
    MapError,
    RewardGenerator,
    dump_config,
    load_config,
    paper_config,
    registry,
)
from sgreward.config import config_from_dict
from sgreward.experiment.settings import (
    Interpretation,
    readings_from_dict,
    readings_toml,
)

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.toml"


def test_paper_config_has_the_papers_values():
    cfg = load_config(PAPER)
    assert cfg == sgreward.paper_config()
    assert cfg.sensor_names == ("vibration", "temperature", "collision")
    vib, temp, coll = cfg.sensors
    # Table 2 ranges.
    assert (vib.min, vib.max, temp.min, temp.max, coll.min, coll.max) == (0, 10, 0, 100, 0, 1)
    # Table 3.
    assert {s.n for s in cfg.sensors} == {0.08}
    assert (vib.delta0, temp.delta0, coll.delta0) == (5.0, 10.0, 0.5)
    assert {s.beta for s in cfg.sensors} == {0.001}
    assert {s.s for s in cfg.sensors} == {20.0}
    assert (vib.k, temp.k, coll.k) == (250.0, 250.0, 2e6)
    # Section 4.3.
    assert (cfg.weighted_average.x1, cfg.weighted_average.x2) == (2.0, 2.4)
    assert (cfg.weighted_average.x3, cfg.weighted_average.x4) == (0.5, 1.1)
    assert cfg.logarithmic.rho == 1.0
    assert vib.predictor.kind == "svr"
    assert (vib.predictor.window, vib.predictor.history) == (5, 100)


def test_round_trip(tmp_path):
    cfg = sgreward.paper_config()
    out = tmp_path / "resolved.toml"
    out.write_text(dump_config(cfg))
    assert load_config(out) == cfg


def test_integration_override(paper_config):
    gen = RewardGenerator.from_config(paper_config, "weighted_average")
    assert gen.integration == paper_config.weighted_average
    with pytest.raises(ConfigError, match=r"method must be one of .*, got 'median'"):
        RewardGenerator.from_config(paper_config, "median")


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


SENSOR = """
[[sensor]]
name = "vibration"
min = 0.0
max = 10.0
{extra}
"""


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ("n = -1", "sensor 'vibration': n must be > 0, got -1"),
        ("n = 0", "sensor 'vibration': n must be > 0, got 0"),
        ('n = "big"', "sensor 'vibration': n must be a number, got 'big'"),
        ("beta = 1.5", "sensor 'vibration': beta must be <= 1, got 1.5"),
        ("beta = 0", "sensor 'vibration': beta must be > 0, got 0"),
        ("s = -2.0", "sensor 'vibration': s must be > 0, got -2.0"),
        ("k = 0", "sensor 'vibration': k must be > 0, got 0"),
        ("gamma_t = 2", "sensor 'vibration': gamma_t must be <= 1, got 2"),
        ("delta0 = 11.0", "sensor 'vibration': delta0 must be < 10, got 11.0"),
        ("colour = 3", "sensor 'vibration': unknown field 'colour'"),
        (
            "[sensor.predictor]\nwindow = 0",
            r"sensor 'vibration'.predictor: window must be >= 1, got 0",
        ),
        (
            "[sensor.predictor]\nwindow = 2.5",
            r"sensor 'vibration'.predictor: window must be an integer",
        ),
        ("[sensor.predictor]\nhistory = 5", r"history must be > window \(5\), got 5"),
        ('[sensor.predictor]\nkind = "lstm"', "kind must be one of svr, linear, last, got 'lstm'"),
        ("[sensor.predictor]\nc = -1", "c must be > 0, got -1"),
        ('[sensor.predictor]\ngamma = "auto"', "gamma must be a number or 'scale', got 'auto'"),
    ],
)
def test_each_bad_sensor_field_is_named(tmp_path, extra, message):
    path = _write(tmp_path, SENSOR.format(extra=extra))
    with pytest.raises(ConfigError, match=message) as info:
        load_config(path)
    assert str(info.value).startswith(f"{path}: ")
    assert info.value.file == str(path)
    assert info.value.table is not None
    assert info.value.field is not None


def test_max_below_min(tmp_path):
    path = _write(tmp_path, '[[sensor]]\nname = "t"\nmin = 5\nmax = 1\n')
    with pytest.raises(ConfigError, match="sensor 't': max must be > 5, got 1"):
        load_config(path)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("gamma_e = 0\n" + SENSOR.format(extra=""), "top level: gamma_e must be > 0, got 0"),
        ("gamma_e = 1.5\n" + SENSOR.format(extra=""), "gamma_e must be <= 1, got 1.5"),
        ("colour = 1\n" + SENSOR.format(extra=""), "top level: unknown field 'colour'"),
        (
            "[integration]\nmethod = 'median'\n" + SENSOR.format(extra=""),
            "integration: method must be one of",
        ),
        (
            "[integration.logarithmic]\nrho = -1\n" + SENSOR.format(extra=""),
            "integration.logarithmic: rho must be > 0",
        ),
        (
            "[integration.weighted_average]\nx4 = 0.0\n" + SENSOR.format(extra=""),
            "x4 must be non-zero",
        ),
        (
            "[integration.weighted_average]\nx9 = 0.0\n" + SENSOR.format(extra=""),
            "unknown field 'x9'",
        ),
        (
            "[predictor]\nwindow = -1\n" + SENSOR.format(extra=""),
            "predictor: window must be >= 1, got -1",
        ),
        ("gamma_e = 0.1\n", "no sensors"),
        ("[[sensor]]\nmin = 0\nmax = 1\n", "sensor #1: name is missing"),
        ('[[sensor]]\nname = "a"\nmax = 1\n', "sensor 'a': min is missing"),
        (SENSOR.format(extra="") * 2, "sensor name 'vibration' appears twice"),
        ("this is = not toml [", "not valid TOML"),
    ],
)
def test_bad_documents(tmp_path, text, message):
    with pytest.raises(ConfigError, match=message):
        load_config(_write(tmp_path, text))


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config"):
        load_config(tmp_path / "nope.toml")


def test_predictor_inherits_defaults(tmp_path):
    text = "[predictor]\nkind = 'linear'\nwindow = 3\n" + SENSOR.format(
        extra="[sensor.predictor]\nwindow = 4"
    )
    cfg = load_config(_write(tmp_path, text))
    assert cfg.sensors[0].predictor.kind == "linear"
    assert cfg.sensors[0].predictor.window == 4


def test_rho_variant_differs_from_the_paper_only_in_rho():
    variant = load_config(PAPER.parent / "rho0.1.toml")
    assert variant.logarithmic.rho == 0.1
    assert (
        variant.replace(logarithmic=sgreward.LogarithmicIntegration(1.0)) == sgreward.paper_config()
    )


def test_gamma_e_variant_differs_from_the_paper_only_in_gamma_e():
    variant = load_config(PAPER.parent / "gamma_e0.005.toml")
    assert variant.gamma_e == 0.005
    paper = sgreward.paper_config()
    assert variant.replace(gamma_e=paper.gamma_e) == paper


def test_a_sensor_named_with_a_newline_is_refused_clearly_in_a_config():
    raw = tomllib.loads(dump_config(paper_config()))
    raw["sensor"][0]["name"] = "a\nb"
    with pytest.raises(ConfigError, match=r"sensor 'a\\nb': name 'a\\nb' must be printable"):
        config_from_dict(raw)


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


CONFIG = sgreward.paper_config()


def test_a_utf8_byte_order_mark_is_accepted_in_configs_and_maps(tmp_path):
    config = tmp_path / "bom.toml"
    config.write_bytes(b"\xef\xbb\xbf" + sgreward.dump_config(CONFIG).encode())
    assert sgreward.load_config(config) == CONFIG
    grid = tmp_path / "bom.txt"
    grid.write_bytes(b"\xef\xbb\xbfS . G\n")
    assert sgreward.envs.load_map(grid).shape == (1, 3)
    latin = tmp_path / "latin.txt"
    latin.write_bytes(b"S . G \xe9\n")
    with pytest.raises(MapError, match=r"latin\.txt: line 1, column 7: byte 0xe9"):
        sgreward.envs.load_map(latin)
