"""Issue 21's reading of what the predictor is fitted on (``PredictorSpec.fit_on``): the last
``H`` inputs once per action (the default), or the current action's own inputs before each
input, as the paper's text words it. Hand-checkable cases, both engines, both APIs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import sgreward
from sgreward import ConfigError, PredictorSpec, RewardGenerator, SensorSpec
from sgreward.config import config_from_dict, dump_config
from sgreward.core.estimators import LinearARPredictor, SVRPredictor
from sgreward.engines import make_generator


def _own(kind: str = "svr", window: int = 2) -> SensorSpec:
    predictor = PredictorSpec(kind=kind, window=window, history=50, fit_on="action")
    return SensorSpec("vibration", 0.0, 10.0, predictor=predictor)


def _stream(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return 5.0 + np.sin(np.arange(n) / 3.0) + 0.3 * rng.uniform(-1, 1, n)


@pytest.mark.parametrize(
    ("kind", "estimator"), [("svr", SVRPredictor), ("linear", LinearARPredictor)]
)
def test_each_input_is_predicted_by_a_fit_on_the_actions_inputs_before_it(kind, estimator):
    gen = RewardGenerator([_own(kind)])
    gen.evaluate_action(_stream(20, 0)[:, None])  # an action before: its inputs must not count
    x = _stream(12, 1)
    result = gen.evaluate_action(x[:, None], trace=True)
    assert result.trace is not None
    predicted = result.trace.prediction[:, 0]
    assert np.isnan(predicted[:3]).all()  # inputs 1..L+1: no (window, next) pair yet
    for n in range(3, 12):  # input n (0-based) from a fit on inputs 0..n-1, range units
        fit = estimator(window=2).fit(x[:n] / 10.0)
        expected = 10.0 * fit.predict(x[None, n - 2 : n] / 10.0)[0]
        assert predicted[n] == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_the_default_fits_on_the_history_across_actions():
    spec = dataclasses.replace(_own(), predictor=PredictorSpec(window=2, history=50))
    gen = RewardGenerator([spec])
    gen.evaluate_action(_stream(20, 0)[:, None])
    result = gen.evaluate_action(_stream(12, 1)[:, None], trace=True)
    assert result.trace is not None
    assert not np.isnan(result.trace.prediction[:, 0]).any()  # the last action's inputs count


def test_both_engines_and_both_apis_agree_on_the_paper_sensors():
    cfg = sgreward.paper_config().with_predictor(fit_on="action")
    fast, ref, stream = (
        make_generator(cfg),
        make_generator(cfg, engine="reference"),
        make_generator(cfg),
    )
    rng = np.random.default_rng(4)
    for k in range(5):
        block = np.column_stack(
            [2 + 0.5 * rng.uniform(-1, 1, 25), 20 + 10 * np.sin(np.arange(25) / 5 + k),
             (rng.random(25) < 0.1).astype(float)]
        )  # fmt: skip
        a, r = fast.evaluate_action(block), ref.evaluate_action(block)
        np.testing.assert_allclose(a.evaluations, r.evaluations, rtol=0, atol=1e-9)
        stream.begin_action()
        for row in block:
            stream.observe(row)
        np.testing.assert_array_equal(stream.end_action().evaluations, a.evaluations)


def test_fit_on_is_validated_and_kept_by_the_toml_writer():
    with pytest.raises(ConfigError, match="fit_on must be one of history, action"):
        PredictorSpec(fit_on="everything")
    cfg = sgreward.paper_config()
    sensors = [{"name": s.name, "min": s.min, "max": s.max} for s in cfg.sensors]
    data = {"gamma_e": 0.02, "predictor": {"fit_on": "action"}, "sensor": sensors}
    loaded = config_from_dict(data)
    assert {s.predictor.fit_on for s in loaded.sensors} == {"action"}
    assert 'fit_on = "action"' in dump_config(loaded)
