"""Small logs and drift (issue 35): the conservative bound, the fast GPD fit, and the rate
a log supports on time blocks held out in turn."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from _support import linear_base
from sgreward.calibration import fit_calibration
from sgreward.calibration._blocks import block_estimate
from sgreward.calibration._tail import CAP_FACTOR, MIN_BOUND_ACTIONS, gpd_fit, tail_quantile


@pytest.mark.parametrize("shape", [-0.3, 0.0, 0.2, 0.5])
def test_fast_gpd_fit_finds_scipys_maximum(shape: float) -> None:
    rng = np.random.default_rng(7)
    for _ in range(5):
        x = stats.genpareto.rvs(shape, scale=2.0, size=60, random_state=rng)
        slow, fast = gpd_fit(x), gpd_fit(x, fast=True)
        nll = [-stats.genpareto.logpdf(x, c, scale=s).sum() for c, s in (slow, fast)]
        assert nll[1] <= nll[0] + 1e-6  # the same maximum, or a higher likelihood
        q = [stats.genpareto.ppf(1 - 1e-3, c, scale=s) for c, s in (slow, fast)]
        assert q[1] == pytest.approx(q[0], rel=0.02)


def test_a_short_log_gets_the_conservative_bound() -> None:
    x = np.random.default_rng(1).normal(size=60)
    tail = tail_quantile(x, 1e-4, conservative=True)
    median = float(np.median(x))
    assert tail.method == "bound"
    assert tail.value == pytest.approx(median + CAP_FACTOR * (x.max() - median))
    assert tail.value > x.max()
    with pytest.raises(Exception, match="too little normal data"):
        tail_quantile(x[: MIN_BOUND_ACTIONS - 1], 1e-4, conservative=True)


def test_block_estimate_sees_drift_that_the_in_sample_rate_hides() -> None:
    rng = np.random.default_rng(3)
    steady = 0.2 * rng.normal(size=200)
    drifting = steady + np.linspace(0.0, 6.0, 200)  # a level that leaves its early range
    flat = block_estimate([(steady, "empirical")], 0.01)
    drift = block_estimate([(drifting, "empirical")], 0.01)
    assert flat is not None
    assert drift is not None
    assert drift.actions == (50, 50, 50, 50)
    assert drift.worst == max(drift.rates)
    assert drift.rate == pytest.approx(np.mean(drift.rates))
    assert drift.rates[-1] > 0.5  # the last block lies beyond what the others show
    assert drift.worst > 10 * max(flat.worst, 0.01)
    assert block_estimate([(steady[:25], "empirical")], 0.01) is None  # too short to say


def test_calibration_states_the_block_rate_of_a_drifting_log() -> None:
    rng = np.random.default_rng(5)
    n = 120
    level = np.linspace(0.0, 3.0, n)  # a temperature that climbs over the log
    blocks = [
        np.column_stack([20.0 + level[k] + rng.normal(0, 0.1, 5), rng.normal(1.0, 0.1, 5)])
        for k in range(n)
    ]
    cal = fit_calibration(blocks, ["temperature", "current"], 0.05, base=linear_base())
    assert cal.blocks is not None
    assert cal.blocks.worst > 2 * cal.false_alarm  # the log says its rate will not hold
    assert cal.measured <= cal.blocks.worst
