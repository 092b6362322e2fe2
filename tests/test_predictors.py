"""Predictors of Eqs. 5-6: the SVR matches scikit-learn, the cheap ones do what they say."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from sklearn.svm import SVR

from sgreward import LastValuePredictor, LinearARPredictor, PredictorSpec, SVRPredictor
from sgreward.core.predictors import training_pairs


def _stream(seed: int = 0, n: int = 100) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate(
        [0.2 + 0.05 * rng.uniform(-1, 1, n // 2), 0.8 + 0.05 * rng.uniform(-1, 1, n - n // 2)]
    )


def test_training_pairs():
    x, y = training_pairs(np.arange(7.0), 3)
    assert x.tolist() == [[0, 1, 2], [1, 2, 3], [2, 3, 4], [3, 4, 5]]
    assert y.tolist() == [3, 4, 5, 6]
    x, y = training_pairs(np.arange(3.0), 3)
    assert x.shape == (0, 3)
    assert y.shape == (0,)


@pytest.mark.parametrize("gamma", ["scale", 2.0])
def test_svr_prediction_equals_sklearn(gamma):
    stream = _stream()
    pred = SVRPredictor(window=5, c=1.0, epsilon=0.1, gamma=gamma)
    pred.fit(stream)
    x, y = training_pairs(stream, 5)
    model = SVR(kernel="rbf", C=1.0, epsilon=0.1, gamma=gamma).fit(x, y)
    windows = np.random.default_rng(1).uniform(0, 1, (50, 5))
    np.testing.assert_allclose(pred.predict(windows), model.predict(windows), rtol=0, atol=1e-12)


def test_svr_batch_equals_single_rows():
    pred = SVRPredictor()
    pred.fit(_stream())
    windows = np.random.default_rng(2).uniform(0, 1, (20, 5))
    batch = pred.predict(windows)
    singles = np.array([pred.predict(w[None, :])[0] for w in windows])
    np.testing.assert_array_equal(batch, singles)


def test_svr_needs_data_and_reuses_cached_fits():
    pred = SVRPredictor(window=5, cache_size=2)
    pred.fit(np.arange(5.0))
    assert not pred.fitted
    a, b, c = _stream(), _stream(seed=3), _stream(seed=4)
    pred.fit(a)
    assert pred.fitted
    sv_a = pred._sv
    pred.fit(b)
    sv_b = pred._sv
    pred.fit(a.copy())  # same training data: the deterministic fit is reused
    assert pred._sv is sv_a
    pred.fit(c)  # evicts the least recently used, b
    pred.fit(b)
    assert pred._sv is not sv_b
    np.testing.assert_array_equal(pred._sv, sv_b)  # refit: the same numbers


def test_svr_deepcopy_is_independent():
    pred = SVRPredictor()
    pred.fit(_stream())
    sv, coef, intercept = pred._sv.copy(), pred._coef.copy(), pred._intercept
    twin = copy.deepcopy(pred)
    twin.fit(_stream(seed=4))
    assert twin._sv.shape != sv.shape or not np.array_equal(twin._sv, sv)  # the twin refit
    np.testing.assert_array_equal(pred._sv, sv)  # the original did not
    np.testing.assert_array_equal(pred._coef, coef)
    assert pred._intercept == intercept


def test_linear_learns_an_autoregression():
    stream = 0.5 + 0.3 * np.sin(np.arange(200) * 0.3)
    pred = LinearARPredictor(window=4, ridge=1e-9)
    pred.fit(stream)
    x, y = training_pairs(stream, 4)
    np.testing.assert_allclose(pred.predict(x), y, atol=1e-6)


def test_last_value():
    pred = LastValuePredictor(window=3)
    assert pred.fitted
    assert pred.predict(np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])).tolist() == [3.0, 6.0]


@pytest.mark.parametrize(
    ("kind", "cls"),
    [("svr", SVRPredictor), ("linear", LinearARPredictor), ("last", LastValuePredictor)],
)
def test_spec_builds(kind, cls):
    built = PredictorSpec(kind=kind, window=3, history=10).build()
    assert isinstance(built, cls)
    assert built.window == 3


def test_compiled_stream_path_equals_window_path():
    from sgreward.core.predictors import sliding_windows

    pred = SVRPredictor()
    pred.fit(_stream())
    stream = np.random.default_rng(5).uniform(0, 10, 40)
    out = np.full(45, np.nan)
    pred.predict_stream(stream, 0.0, 10.0, out, 5)
    generic = 0.0 + 10.0 * pred.predict((sliding_windows(stream, 5) - 0.0) / 10.0)
    np.testing.assert_array_equal(out[5:41], generic)
    assert np.isnan(out[:5]).all()
