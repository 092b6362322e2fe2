"""The linear predictor's fit (core/linear_solver.py) against numpy's least squares."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sgreward import PredictorSpec, RewardGenerator, SensorSpec
from sgreward.core.linear_solver import (
    drop_sums,
    fit_from_sums,
    fit_linear,
    fit_work,
    push_sums,
    refresh_sums,
)


def lstsq_fit(stream: np.ndarray, window: int, ridge: float) -> tuple[np.ndarray, float]:
    """The ridge system solved the way 0.3 did: numpy/LAPACK on the pair matrix."""
    x = np.lib.stride_tricks.sliding_window_view(stream[:-1], window)
    y = stream[window:]
    xm, ym = x.mean(axis=0), y.mean()
    xc = x - xm
    a = np.linalg.lstsq(xc.T @ xc + ridge * np.eye(window), xc.T @ (y - ym), rcond=None)[0]
    return a, float(ym - xm @ a)


def predictions(stream: np.ndarray, window: int, a: np.ndarray, b: float) -> np.ndarray:
    return np.lib.stride_tricks.sliding_window_view(stream, window) @ a + b


STREAMS = {
    "uniform": lambda rng, n: rng.random(n),
    "quantised": lambda rng, n: np.round(rng.random(n) * 3) / 3,  # singular at ridge 0
    "trend": lambda rng, n: np.linspace(0, 1, n) + 1e-3 * rng.random(n),
    "constant": lambda rng, n: np.full(n, 0.7),
    "raw units": lambda rng, n: 1e6 + rng.random(n),
}


@pytest.mark.parametrize("shape", sorted(STREAMS))
@pytest.mark.parametrize("ridge", [0.0, 1e-3, 1.0])
def test_the_fit_predicts_as_lstsq_does(shape: str, ridge: float) -> None:
    rng = np.random.default_rng(7)
    for _ in range(30):
        window = int(rng.integers(1, 10))
        stream = STREAMS[shape](rng, int(rng.integers(window + 2, 150)))
        coef = np.zeros(window)
        b = fit_linear(stream, window, ridge, coef)
        a, b_ref = lstsq_fit(stream, window, ridge)
        scale = max(1.0, float(np.abs(stream).max()))
        ours, ref = predictions(stream, window, coef, b), predictions(stream, window, a, b_ref)
        np.testing.assert_allclose(ours / scale, ref / scale, rtol=0, atol=1e-11)


def test_a_constant_stream_at_ridge_0_predicts_the_constant_by_the_minimum_norm() -> None:
    coef = np.full(4, np.nan)
    assert fit_linear(np.full(20, 0.25), 4, 0.0, coef) == 0.25
    np.testing.assert_array_equal(coef, np.zeros(4))


@given(
    st.integers(1, 6),
    st.integers(0, 40),
    st.lists(st.floats(0.0, 1.0), min_size=80, max_size=300),
)
def test_running_sums_fit_as_the_direct_fit(window: int, extra: int, values: list[float]) -> None:
    """Sums kept input by input (and refreshed as the generator does) fit like a refit."""
    history = window * window + window + 1 + extra
    stream = np.array(values)
    sums, start, age = np.zeros(window + 3), 0, 0
    for new in range(stream.shape[0]):
        if age >= history or age >= new - start:
            refresh_sums(stream[start:new].copy(), window, sums)
            age = 0
        if new - start == history:
            drop_sums(stream, start, new, window, sums)
            start += 1
        push_sums(stream, start, new, window, sums)
        age += 1
    kept = stream[start:].copy()
    if kept.shape[0] <= window:
        return
    a_sums, a_direct = np.zeros(window), np.zeros(window)
    work = np.full(fit_work(kept.shape[0], window) + 3, np.nan)  # no entry read unwritten
    b_sums = fit_from_sums(kept, window, 1e-3, sums, a_sums, work)
    b_direct = fit_linear(kept, window, 1e-3, a_direct)
    np.testing.assert_allclose(
        predictions(kept, window, a_sums, b_sums),
        predictions(kept, window, a_direct, b_direct),
        rtol=0,
        atol=1e-11,
    )


def test_the_generator_fits_from_its_sums_as_a_refit_would() -> None:
    spec = SensorSpec(
        name="x", min=0.0, max=10.0, n=0.05, delta0=5.0, beta=0.01, s=1.0, k=1.44,
        gamma_t=0.9, predictor=PredictorSpec(kind="linear", window=3, history=40),
    )  # fmt: skip
    gen = RewardGenerator([spec])
    rng = np.random.default_rng(3)
    for _ in range(500):
        gen.evaluate_action(rng.uniform(2, 8, (int(rng.integers(1, 4)), 1)))
    fit = gen.learned_state()["x"]["predictor"]
    assert isinstance(fit, dict)
    history = np.asarray(fit["history"]) / 10.0
    coef = np.zeros(3)
    b = fit_linear(history, 3, spec.predictor.ridge, coef)
    np.testing.assert_allclose(np.asarray(fit["coef"]), coef, rtol=0, atol=1e-12)
    assert abs(float(fit["intercept"]) - b) <= 1e-12  # type: ignore[arg-type]
