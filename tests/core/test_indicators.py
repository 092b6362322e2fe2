"""Eqs. 1, 4, 7 and 9-11 at hand-computed points, and their ranges."""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sgreward import (
    ConfigError,
    SensorInputError,
)
from sgreward.core import indicators
from sgreward.core.indicators import (
    combine,
    combine_with_count,
    magnitude,
    no_input,
    predictability,
)

finite = st.floats(allow_nan=False, allow_infinity=False)
anyfloat = st.floats(allow_nan=False)


def test_magnitude_hand_point():
    # Eq. 1 at mu=8, delta=5, max=10, N=0.08: z = (8 - 7.5) / (0.08 * 5) = 1.25.
    assert magnitude(8.0, 5.0, 10.0, 0.08) == pytest.approx(1.0 / (1.0 + math.exp(1.25)), rel=1e-15)


def test_magnitude_midpoint_and_direction():
    # At mu = (max + delta) / 2 the sigmoid is exactly 0.5; smaller inputs evaluate higher.
    assert magnitude(7.5, 5.0, 10.0, 0.08) == 0.5
    assert magnitude(2.0, 5.0, 10.0, 0.08) > 0.99
    assert magnitude(10.0, 5.0, 10.0, 0.08) < 0.01


def test_magnitude_broadcasts():
    mu = np.linspace(0, 10, 11)[:, None]
    delta = np.array([2.0, 5.0, 8.0])
    out = magnitude(mu, delta, 10.0, 0.08)
    assert out.shape == (11, 3)
    assert out.dtype == np.float64
    assert np.all(np.diff(out, axis=0) <= 0)  # decreasing in mu


def test_predictability_hand_point():
    assert predictability(2.0, 20.0) == pytest.approx(math.exp(-4.0 / 20.0))
    assert predictability(0.0, 20.0) == 1.0


def test_no_input_hand_point():
    assert no_input(250.0, 250.0) == pytest.approx(math.exp(-1.0))
    assert no_input(0.0, 2e6) == 1.0


@pytest.mark.parametrize("x", [1e300, -1e300, 1e308, -1e308, np.inf, -np.inf])
def test_extreme_inputs_stay_in_range_without_warnings(x):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        values = [
            magnitude(x, 5.0, 10.0, 0.08),
            magnitude(5.0, x, 10.0, 0.08) if np.isfinite(x) else magnitude(5.0, 5.0, 10.0, 0.08),
            predictability(x, 20.0),
            no_input(abs(x), 250.0),
        ]
    for v in values:
        assert 0.0 <= float(v) <= 1.0


def test_magnitude_extremes_have_the_right_limits():
    assert magnitude(1e300, 5.0, 10.0, 0.08) == 0.0
    assert magnitude(-1e300, 5.0, 10.0, 0.08) == 1.0


def test_magnitude_degenerate_threshold_is_a_step():
    # delta == max: the denominator vanishes; the sigmoid becomes a step at mu = max.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert magnitude(11.0, 10.0, 10.0, 0.08) == 0.0
        assert magnitude(9.0, 10.0, 10.0, 0.08) == 1.0
        assert magnitude(10.0, 10.0, 10.0, 0.08) == 0.5


def test_combine_geometric_mean_of_the_low_ones():
    # Eqs. 9-11: only E < 0.5 enter; m-th root of their product.
    assert combine(0.2, 0.8, 0.3) == pytest.approx(math.sqrt(0.2 * 0.3))
    assert combine(0.1, 0.9, 0.9) == pytest.approx(0.1)
    assert combine(0.1, 0.2, 0.4) == pytest.approx((0.1 * 0.2 * 0.4) ** (1 / 3))
    assert combine(0.5, 0.7, 1.0) == 0.5  # m = 0: exactly 0.5 (0.5 itself is not danger)
    e, m = combine_with_count([0.2, 0.5, 0.0], [0.8, 0.5, 0.9], [0.3, 0.9, 0.9])
    assert m.tolist() == [2, 0, 1]
    assert e[2] == 0.0  # a zero indicator gives a zero evaluation, without a warning


@given(anyfloat, finite, st.floats(-1e6, 1e6), st.floats(1e-6, 1e3))
def test_magnitude_in_unit_interval(mu, delta, mx, n):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v = float(magnitude(mu, delta, mx, n))
    assert 0.0 <= v <= 1.0


@given(anyfloat, st.floats(1e-9, 1e9))
def test_predictability_in_unit_interval(err, s):
    v = float(predictability(abs(err), s))
    assert 0.0 <= v <= 1.0


@given(st.floats(0, 1e308), st.floats(1e-9, 1e9))
def test_no_input_in_unit_interval(d, k):
    assert 0.0 <= float(no_input(d, k)) <= 1.0


unit = st.floats(0.0, 1.0)


@given(unit, unit, unit)
def test_combine_in_unit_interval_and_not_above_its_dangers(a, b, c):
    e = float(combine(a, b, c))
    assert 0.0 <= e <= 1.0
    low = [x for x in (a, b, c) if x < 0.5]
    if low:
        assert min(low) - 1e-12 <= e <= max(low) + 1e-12
    else:
        assert e == 0.5


# ---------------------------------------------------------------------- 3. public functions
def test_magnitude_is_in_range_where_it_returned_nan():
    assert 0.0 <= float(indicators.magnitude(1.6e308, -1e308, 0.0, 2.0)) <= 1.0
    assert float(indicators.magnitude(math.inf, 8.988e307, 0.0, 2.0)) in (0.0, 1.0)
    values = [-1.7e308, -1e308, -1e154, -1.0, -1e-310, 0.0, 1e-310, 1.0, 1e154, 1e308, 1.7e308]
    grid = np.array(list(itertools.product([*values, math.inf, -math.inf], values, values)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for n in (1e-300, 0.08, 2.0, 1e300):
            out = indicators.magnitude(grid[:, 0], grid[:, 1], grid[:, 2], n)
            assert ((out >= 0) & (out <= 1)).all()


def test_limits_and_refusals_of_the_other_indicators():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert float(indicators.predictability(1e300, 20.0)) == 0.0
        assert float(indicators.predictability(math.inf, 20.0)) == 0.0
        assert float(indicators.no_input(math.inf, 250.0)) == 0.0
    with pytest.raises(ConfigError, match="s must be finite and > 0"):
        indicators.predictability(1e300, math.inf)
    with pytest.raises(ConfigError, match="k must be finite and > 0"):
        indicators.no_input(math.inf, math.inf)
    with pytest.raises(SensorInputError, match="NaN"):
        indicators.magnitude(math.nan, 5.0, 10.0, 0.08)
