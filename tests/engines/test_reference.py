"""The reference engine (scikit-learn's SVR): the same checks and refusals as the fast one."""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

import sgreward
import sgreward.envs
from sgreward import (
    ActionStateError,
    ConfigError,
    PredictorSpec,
    SensorInputError,
    SensorSpec,
    make_generator,
)
from sgreward.cli import main

CONFIG = sgreward.paper_config()


# ---------------------------------------------------------------------- 4. reference engine
def test_reference_engine_checks_like_the_fast_one():
    ref = make_generator(CONFIG, engine="reference")
    with pytest.raises(ActionStateError, match="begin_action"):
        ref.observe([1.0, 20.0, 0.0])
    ref.begin_action()
    with pytest.raises(SensorInputError, match="sensor 'temperature' is nan"):
        ref.observe([1.0, math.nan, 0.0])
    with pytest.raises(SensorInputError, match=r"shape \(2,\), expected \(3,\)"):
        ref.observe([1.0, 2.0])
    assert [s.count for s in ref.sensors] == [0, 0, 0]  # type: ignore[attr-defined]
    ref.observe([1.0, 20.0, 0.0])
    ref.end_action()
    with pytest.raises(ActionStateError, match="outside an action"):
        ref.end_action()


def test_reference_engine_survives_a_threshold_at_its_maximum():
    spec = SensorSpec("s", 0.0, 1.0, delta0=0.5, beta=1.0)  # delta jumps to mu = max
    for engine in ("fast", "reference"):
        gen = make_generator(sgreward.SGRConfig((spec,)), engine=engine)
        result = gen.evaluate_action(np.ones((10, 1)))
        assert 0.0 <= result.evaluations[0] <= 1.0


def test_reference_engine_refuses_predictors_it_does_not_implement():
    linear = dataclasses.replace(CONFIG.sensors[0], predictor=PredictorSpec(kind="linear"))
    with pytest.raises(ConfigError, match="only the paper's SVR"):
        make_generator(CONFIG.replace(sensors=(linear, *CONFIG.sensors[1:])), engine="reference")


# ---------------------------------------------------------------------- 7. exit 2, no traceback
@pytest.fixture
def config_toml(tmp_path: Path) -> Path:
    path = tmp_path / "robot.toml"
    path.write_text(sgreward.dump_config(CONFIG))
    return path


def test_evaluate_on_the_reference_engine_with_a_huge_cell(tmp_path, config_toml):
    log = tmp_path / "log.csv"
    log.write_text("vibration,temperature,collision\n1e308,20,0\n2,20,0\n")
    status = main(
        ["evaluate", str(log), "--config", str(config_toml), "--inputs-per-action", "2",
         "--engine", "reference", "--out", str(tmp_path / "out"), "--no-plot"]
    )  # fmt: skip
    assert status == 0


def test_reference_engine_without_scikit_learn_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "sklearn", None)
    monkeypatch.setitem(sys.modules, "sklearn.svm", None)
    with pytest.raises(ConfigError, match=r"pip install 'sgreward\[reference\]'") as info:
        make_generator(sgreward.paper_config(), engine="reference")
    assert info.value.field == "engine"
    assert "\n" not in str(info.value)
    make_generator(sgreward.paper_config())  # the fast engine needs no scikit-learn
