"""Issue 24, item 9: a config is accepted only if one action costs at most about 1 s.

The bound is counted, not timed (the suite makes no timing assertions): the predictors'
work per action, window x history x (history + 1000) summed over the SVR sensors, at most
MAX_WORK, and at most MAX_SENSORS sensors. docs/contract.md has the timings behind it."""

from __future__ import annotations

import pytest

import sgreward
import sgreward.envs
from sgreward import (
    ConfigError,
    LogarithmicIntegration,
    PredictorSpec,
    RewardGenerator,
    SensorSpec,
    WeightedAverageIntegration,
)
from sgreward._validation import MAX_SENSORS, MAX_WORK


def _specs(n: int, window: int, history: int, kind: str = "svr") -> list[SensorSpec]:
    p = PredictorSpec(kind=kind, window=window, history=history, c=1e6)
    return [SensorSpec(f"s{i}", 0.0, 1.0, delta0=0.5, predictor=p) for i in range(n)]


def test_the_campaigns_config_of_many_costly_sensors_is_refused():
    # window 1000, history 2000, C = 1e6, 30 sensors: 23 s to minutes per action before.
    with pytest.raises(ConfigError, match="work per action"):
        RewardGenerator(_specs(30, 1000, 2000))
    base = sgreward.paper_config()
    with pytest.raises(ConfigError, match="largest: sensor 's0'"):
        base.replace(sensors=tuple(_specs(30, 1000, 2000)))


def test_a_single_sensor_at_the_budget_is_accepted_and_one_step_beyond_refused():
    # 500 x 2000 x 3000 = 3e9 > 2e9; 300 x 2000 x 3000 = 1.8e9 <= 2e9
    assert 300 * 2000 * 3000 <= MAX_WORK < 500 * 2000 * 3000
    RewardGenerator(_specs(1, 300, 2000))
    with pytest.raises(ConfigError, match="work per action"):
        RewardGenerator(_specs(1, 500, 2000))


def test_too_many_sensors_are_refused_and_last_value_predictors_cost_no_fit():
    with pytest.raises(ConfigError, match=f"at most {MAX_SENSORS} sensors"):
        RewardGenerator(_specs(MAX_SENSORS + 1, 5, 100))
    RewardGenerator(_specs(MAX_SENSORS, 1000, 2000, kind="last"))  # no SVR: no fit work
    RewardGenerator(_specs(MAX_SENSORS, 5, 100))  # 256 paper-sized sensors are fine


# ---------------------------------------------------------------------- 2. accepted configs
@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: PredictorSpec(c=1e308), r"c must be <= 1e\+06, got 1e\+308 \(the solver"),
        (lambda: WeightedAverageIntegration(x1=-1000.0), "x1 must be >= -100"),
        (lambda: WeightedAverageIntegration(x4=5e-324), r"\|x4\| >= 1e-06"),
        (lambda: LogarithmicIntegration(rho=1e308), r"rho must be <= 1e\+06"),
        (lambda: PredictorSpec(history=10**6), "history must be <= 2000"),
        (lambda: SensorSpec("v", -1e300, 1e300), r"min must be >= -1e\+12"),
    ],
)
def test_unbounded_fields_are_bounded_with_a_reason(build, message):
    with pytest.raises(ConfigError, match=message):
        build()
