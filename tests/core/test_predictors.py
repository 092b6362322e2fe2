"""The predictor kernels (sgreward.core.predictors): training pairs, fits reused, stream paths."""

from __future__ import annotations

import numpy as np

import sgreward
from sgreward import SVRPredictor
from sgreward.core.predictors import training_pairs


def test_training_pairs():
    x, y = training_pairs(np.arange(7.0), 3)
    assert x.tolist() == [[0, 1, 2], [1, 2, 3], [2, 3, 4], [3, 4, 5]]
    assert y.tolist() == [3, 4, 5, 6]
    x, y = training_pairs(np.arange(3.0), 3)
    assert x.shape == (0, 3)
    assert y.shape == (0,)


def test_the_generator_reuses_a_fit_on_a_history_it_has_seen():
    gen = sgreward.RewardGenerator.from_config(sgreward.paper_config())
    block = np.column_stack([np.full(100, 2.0), np.full(100, 20.0), np.zeros(100)])
    for _ in range(3):
        gen.evaluate_action(block)
    fits = gen.state.cache_next.copy()
    coef = gen.state.cache_coef.copy()
    for _ in range(5):  # the same constant history every time: no new fit
        gen.evaluate_action(block)
    np.testing.assert_array_equal(gen.state.cache_next, fits)
    np.testing.assert_array_equal(gen.state.cache_coef, coef)


def _stream(seed: int = 0, n: int = 100) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate(
        [0.2 + 0.05 * rng.uniform(-1, 1, n // 2), 0.8 + 0.05 * rng.uniform(-1, 1, n - n // 2)]
    )


def test_stream_kernel_equals_the_window_path():
    from sgreward.core.predictors import KIND_CODES, predict_stream, sliding_windows

    pred = SVRPredictor().fit(_stream())
    stream = np.random.default_rng(5).uniform(0, 10, 40)
    out = np.full(45, np.nan)
    predict_stream(
        KIND_CODES["svr"], stream, 5, 0.0, 10.0, pred.support_, pred.coef_, pred.index_,
        pred.coef_.shape[0], pred.intercept_, pred.gamma_, out, 5, True,
    )  # fmt: skip
    generic = 0.0 + 10.0 * pred.predict((sliding_windows(stream, 5) - 0.0) / 10.0)
    np.testing.assert_array_equal(out[5:41], generic)
    assert np.isnan(out[:5]).all()
