"""Eqs. 13-17 against the paper's Tables 6 and 7, and the property that separates them."""

from __future__ import annotations

import itertools
import math
import random

import numpy as np
import pytest
from hypothesis import assume, find, given, settings
from hypothesis import strategies as st

from sgreward import (
    ConfigError,
    LogarithmicIntegration,
    SensorInputError,
    WeightedAverageIntegration,
)
from sgreward.engines._reference import reference_logarithmic, reference_weighted_average

R_STEP = -0.05  # Table 1, Eq. 29 (no goal reward at the branch points)

# Table 7: (label, reward, [vib, temp, coll] evaluations).
TABLE7 = [
    ("((3,b),up)", -1.017360, [0.155395, 0.213625, 0.5]),
    ("((5,b),down)", -0.688434, [0.106486, 0.5, 0.5]),
    ("((3,f),up)", -0.635723, [0.5, 0.203711, 0.5]),
    ("((5,f),down)", -0.993790, [0.129237, 0.301062, 0.5]),
]
# Table 6.
TABLE6 = [
    ("((3,b),up)", -0.756178, [0.115371, 0.196597, 0.5]),
    ("((5,b),down)", -0.874597, [0.0877015, 0.5, 0.5]),
    ("((3,f),up)", -0.639627, [0.5, 0.205187, 0.5]),
    ("((5,f),down)", -0.824031, [0.0665316, 0.218741, 0.5]),
]


@pytest.mark.parametrize(("label", "reward", "evaluations"), TABLE7)
def test_table7_proposed_rewards(label, reward, evaluations):
    ours = R_STEP + float(LogarithmicIntegration(rho=1.0)(evaluations))
    assert ours == pytest.approx(reward, abs=1e-5), label


def test_table7_needs_the_inactive_sensors_left_out():
    # Section 2.3: sensors that stayed at 0.5 (m = 0) are not integrated. Integrating
    # them anyway gives -1.191346 for ((3,b),up), far from the table's -1.017360.
    ev = np.array(TABLE7[0][2])
    everything = R_STEP + float(LogarithmicIntegration()(ev, active=np.ones(3, dtype=bool)))
    assert everything == pytest.approx(-1.191346, abs=1e-6)


@pytest.mark.parametrize(("label", "reward", "evaluations"), [TABLE6[1], TABLE6[2]])
def test_table6_single_danger_rows(label, reward, evaluations):
    # One active sensor: the weight cancels, M*_prev = 2 M_E - 1.
    ours = R_STEP + float(WeightedAverageIntegration()(evaluations))
    assert ours == pytest.approx(reward, abs=1e-6), label


@pytest.mark.parametrize(
    ("label", "paper", "printed", "evaluations"),
    [
        ("((3,b),up)", -0.756178, -0.793856, TABLE6[0][2]),
        ("((5,f),down)", -0.824031, -0.911965, TABLE6[3][2]),
    ],
)
def test_table6_two_danger_rows_do_not_follow_from_printed_eq15(label, paper, printed, evaluations):
    """The known gap: Eq. 15 as printed does not give Table 6's two-danger rewards.

    We implement Eq. 15 as printed (x1=2.0, x2=2.4, x3=0.5, x4=1.1); the README explains
    the gap. This test pins both our value and the size of the gap.
    """
    ours = R_STEP + float(WeightedAverageIntegration(2.0, 2.4, 0.5, 1.1)(evaluations))
    assert ours == pytest.approx(printed, abs=1e-6), label
    assert abs(ours - paper) > 0.03, f"{label}: the gap to the paper closed; update the docs"


def test_table6_still_rates_two_dangers_above_one():
    # The paper's point survives the gap: ((3,b),up), two dangers, is rated above
    # ((5,b),down), one danger, by the weighted average.
    prev = WeightedAverageIntegration()
    assert float(prev(TABLE6[0][2])) > float(prev(TABLE6[1][2]))


def test_x4_cancels():
    ev = [0.1, 0.3, 0.45]
    assert float(WeightedAverageIntegration(x4=1.1)(ev)) == pytest.approx(
        float(WeightedAverageIntegration(x4=-7.0)(ev)), rel=1e-12
    )


def test_no_active_sensor_gives_zero():
    for integ in (LogarithmicIntegration(), WeightedAverageIntegration()):
        assert float(integ([0.5, 0.5, 0.5])) == 0.0
        assert float(integ([0.1, 0.2], active=np.array([False, False]))) == 0.0
        assert math.copysign(1.0, float(integ([0.5, 0.5]))) == 1.0  # +0.0, not -0.0


def test_batch_axes():
    ev = np.array([row[2] for row in TABLE7])  # (4, 3)
    out = LogarithmicIntegration()(ev)
    assert out.shape == (4,)
    for i in range(4):
        assert out[i] == float(LogarithmicIntegration()(ev[i]))
    stacked = np.stack([ev, ev])  # (2, 4, 3)
    assert WeightedAverageIntegration()(stacked).shape == (2, 4)


def test_explicit_mask_overrides_the_half_convention():
    # A sensor that indicated danger but ended exactly at 0.5 is still integrated.
    ev = np.array([0.5, 0.2])
    assert float(LogarithmicIntegration()(ev, active=np.array([True, True]))) == pytest.approx(
        -math.log(1 + 0.5 + 0.8)
    )


def test_bad_evaluations_and_parameters():
    with pytest.raises(SensorInputError, match="outside"):
        LogarithmicIntegration()([0.2, 1.5])
    with pytest.raises(SensorInputError, match="not finite"):
        WeightedAverageIntegration()([np.nan, 0.2])
    with pytest.raises(SensorInputError, match="boolean"):
        LogarithmicIntegration()([0.2, 0.3], active=np.array([1, 0]))
    with pytest.raises(ConfigError, match="rho must be > 0, got -1"):
        LogarithmicIntegration(rho=-1)
    with pytest.raises(ConfigError, match="x4 must be non-zero"):
        WeightedAverageIntegration(x4=0.0)


evals = st.lists(st.floats(0.0, 1.0), min_size=1, max_size=8)


@given(evals, st.data())
def test_proposed_falls_strictly_when_an_active_evaluation_falls(values, data):
    ev = np.array(values)
    i = data.draw(st.integers(0, len(values) - 1))
    assume(ev[i] >= 1e-6)  # a fall must be resolvable in float64 next to 1 + sum
    drop = data.draw(st.floats(1e-6, float(ev[i])))
    lower = ev.copy()
    lower[i] = ev[i] - drop
    active = np.ones(len(values), dtype=bool)
    integ = LogarithmicIntegration(rho=data.draw(st.floats(0.01, 10.0)))
    assert float(integ(lower, active)) < float(integ(ev, active))


@given(evals, st.floats(0.0, 0.5, exclude_max=True))
def test_proposed_falls_strictly_when_a_dangerous_sensor_is_added(values, new):
    ev = np.array(values)
    integ = LogarithmicIntegration()
    before = float(integ(ev, np.ones(len(ev), dtype=bool)))
    after = float(integ(np.append(ev, new), np.ones(len(ev) + 1, dtype=bool)))
    assert after < before


def test_weighted_average_violates_the_property():
    """The paper's point, found by search: adding a dangerous sensor can raise M*_prev."""
    prev = WeightedAverageIntegration()
    pair = st.tuples(st.floats(0.0, 0.49), st.floats(0.0, 0.49))

    def adding_danger_helps(p: tuple[float, float]) -> bool:
        one = float(prev([p[0]], np.array([True])))
        two = float(prev([p[0], p[1]], np.array([True, True])))
        return two > one

    a, b = find(
        pair,
        adding_danger_helps,
        settings=settings(database=None, max_examples=2000),
        random=random.Random(0),
    )
    assert float(prev([a, b], np.array([True, True]))) > float(prev([a], np.array([True])))
    # The proposed method never does this on the same counterexample.
    prop = LogarithmicIntegration()
    assert float(prop([a, b], np.array([True, True]))) < float(prop([a], np.array([True])))


@given(evals)
def test_matches_the_plain_reference(values):
    ev = np.array(values)
    active = ev != 0.5
    assert float(LogarithmicIntegration(rho=0.7)(ev)) == pytest.approx(
        reference_logarithmic(values, active.tolist(), 0.7), abs=1e-12
    )
    ours = float(WeightedAverageIntegration()(ev))
    ref = reference_weighted_average(values, active.tolist(), 2.0, 2.4, 0.5, 1.1)
    assert ours == pytest.approx(ref, rel=1e-9, abs=1e-9)


def test_weighted_average_is_finite_across_its_bounds():
    ev = np.array([0.05, 0.223, 0.3, 0.49, 0.0, 1.0])
    for x in itertools.product([-100.0, 0.0, 100.0], [-1e3, 2.4, 1e3], [-1e3, 0.5], [1e-6, -1e6]):
        integ = WeightedAverageIntegration(*x)
        for mask in itertools.product([False, True], repeat=3):
            value = integ(ev[:3], np.array(mask)) if any(mask) else integ(ev[:3])
            assert np.isfinite(value)
