"""Predictors of Eqs. 5-6: the SVR matches scikit-learn, the cheap ones do what they say."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sklearn.svm import SVR

import sgreward
import sgreward.envs
from sgreward import (
    LastValuePredictor,
    LinearARPredictor,
    PredictorSpec,
    RewardGenerator,
    SVRPredictor,
)
from sgreward.core.estimators import estimator_for
from sgreward.core.predictors import training_pairs
from sgreward.errors import NotFittedError


def _stream(seed: int = 0, n: int = 100) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate(
        [0.2 + 0.05 * rng.uniform(-1, 1, n // 2), 0.8 + 0.05 * rng.uniform(-1, 1, n - n // 2)]
    )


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


def test_estimators_follow_scikit_learn_conventions():
    stream = _stream()
    pred = SVRPredictor()
    assert pred.fit(stream) is pred
    x, y = training_pairs(stream, 5)
    model = SVR(kernel="rbf", C=1.0, epsilon=0.1, gamma="scale").fit(x, y)
    np.testing.assert_array_equal(pred.support_vectors_, model.support_vectors_)
    np.testing.assert_allclose(pred.dual_coef_, model.dual_coef_[0], rtol=0, atol=1e-12)
    assert pred.intercept_ == pytest.approx(model.intercept_[0], abs=1e-12)
    assert pred.gamma_ == model._gamma
    with pytest.raises(sgreward.ConfigError, match="longer than window"):
        SVRPredictor(window=5).fit(np.arange(5.0))


def test_linear_learns_an_autoregression():
    stream = 0.5 + 0.3 * np.sin(np.arange(200) * 0.3)
    pred = LinearARPredictor(window=4, ridge=1e-9)
    pred.fit(stream)
    x, y = training_pairs(stream, 4)
    np.testing.assert_allclose(pred.predict(x), y, atol=1e-6)


def test_last_value():
    pred = LastValuePredictor(window=3)
    assert pred.predict(np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])).tolist() == [3.0, 6.0]


@pytest.mark.parametrize(
    ("kind", "cls"),
    [("svr", SVRPredictor), ("linear", LinearARPredictor), ("last", LastValuePredictor)],
)
def test_spec_builds(kind, cls):
    built = estimator_for(PredictorSpec(kind=kind, window=3, history=10))
    assert isinstance(built, cls)
    assert built.window == 3


CONFIG = sgreward.paper_config()


PAVED = np.column_stack([np.full(100, 2.0), np.full(100, 20.0), np.zeros(100)])


def test_linear_predictor_without_ridge_on_a_constant_stream():
    predictor = LinearARPredictor(window=5, ridge=0.0)
    for _ in range(3):
        predictor.fit(np.full(100, 0.2))
        np.testing.assert_allclose(predictor.predict(np.full((4, 5), 0.2)), 0.2, atol=1e-12)
    linear = dataclasses.replace(
        CONFIG.sensors[1], predictor=PredictorSpec(kind="linear", ridge=0.0)
    )
    gen = RewardGenerator([CONFIG.sensors[0], linear, CONFIG.sensors[2]])
    for _ in range(5):  # raised LinAlgError on every action after the first before
        assert np.isfinite(gen.evaluate_action(PAVED).reward)


@pytest.mark.parametrize(
    ("cls", "own"),
    [
        (SVRPredictor, {"c", "epsilon", "gamma"}),
        (LinearARPredictor, {"ridge"}),
        (LastValuePredictor, set()),
    ],
)
def test_each_estimator_holds_only_its_own_parameters(cls, own):
    assert set(vars(cls())) == {"window"} | own


@pytest.mark.parametrize("cls", [SVRPredictor, LinearARPredictor])
def test_predicting_before_fitting_says_so(cls):
    pred = cls(window=3)
    with pytest.raises(NotFittedError, match=f"{cls.__name__} is not fitted yet; call fit"):
        pred.predict(np.zeros((2, 3)))
    with pytest.raises(AttributeError):  # scikit-learn's convention: also an AttributeError
        pred.predict(np.zeros((2, 3)))
    assert LastValuePredictor(window=3).predict(np.array([[1.0, 2.0, 3.0]])).tolist() == [3.0]
