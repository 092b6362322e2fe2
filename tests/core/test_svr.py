"""The compiled libsvm transcription's parts (``core.svr_solver``, ``core.rbf_kernel``).

``tests/engines/test_engines.py`` holds the whole solver to scikit-learn at the paper's window
(L = 5); here are its pieces, and the other widths the kernel's loops treat apart.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sgreward.core._rbf_kernel import exp_float32, exp_neg, q_matrix, rbf_expansion
from sgreward.core._svr_estimator import fit_rbf_svr
from sgreward.core._svr_solver import _order_key, solve_epsilon_svr
from sgreward.core.predictors import training_pairs

_ARGS = np.concatenate(
    [
        -np.geomspace(1e-300, 708.0, 60_000),
        -np.random.default_rng(0).uniform(0.0, 50.0, 40_000),
        [0.0, -0.0, -1e-320, -707.9],
    ]
)


@numba.njit
def _exp_all(v: np.ndarray) -> np.ndarray:
    out = np.empty_like(v)
    for t in range(v.shape[0]):
        out[t] = exp_neg(v[t])
    return out


def _libsvm_square(x: np.ndarray) -> np.ndarray:
    """``|x_a|^2`` summed over features in order, as libsvm's ``x_square``."""
    return np.array([sum(row[c] * row[c] for c in range(x.shape[1])) for row in x])


def _ulps(ours: np.ndarray, libm: np.ndarray) -> float:
    return float(np.max(np.abs(ours - libm) / np.spacing(libm)))


def test_exp_neg_is_within_one_ulp_of_libm():
    assert _ulps(_exp_all(_ARGS), np.exp(_ARGS)) <= 1.0


def test_the_fused_exponential_rounds_to_libm_in_float32():
    """The kernel's FMA-compiled exponential: float32 entries equal float32(libm exp)."""
    out = np.empty(_ARGS.shape[0], dtype=np.float32)
    exp_float32(_ARGS, out)
    np.testing.assert_array_equal(out, np.exp(_ARGS).astype(np.float32))


@numba.njit
def _expansion_one_by_one(scaled, starts, window, svt, coef, gamma):
    """Eq. 6's sum window by window, term by term: the plain form of ``rbf_expansion``."""
    out = np.empty(starts.shape[0])
    for k in range(starts.shape[0]):
        acc = 0.0
        for q in range(svt.shape[1]):
            d = 0.0
            for col in range(window):
                t = scaled[starts[k] + col] - svt[col, q]
                d += t * t
            acc += coef[q] * exp_neg(-gamma * d)
        out[k] = acc
    return out


@pytest.mark.parametrize("n_windows", [1, 3, 4, 5, 31, 32, 33, 37, 100])
@pytest.mark.parametrize("window", [1, 5])
def test_rbf_expansion_is_the_window_by_window_sum(n_windows, window):
    """Blocks of 32 windows, four sums side by side: the same bits as one window at a time."""
    rng = np.random.default_rng(n_windows * 10 + window)
    scaled = 2.0 + 0.5 * rng.uniform(-1.0, 1.0, n_windows + window + 20)
    starts = np.sort(rng.choice(n_windows + 20, n_windows, replace=False)).astype(np.int64)
    svt = rng.uniform(1.5, 2.5, (window, 23))
    coef = rng.normal(size=23)
    out = np.full(n_windows, np.nan)
    rbf_expansion(scaled, starts, window, svt, coef, 0.7, out)
    expected = _expansion_one_by_one(scaled, starts, window, svt, coef, 0.7)
    np.testing.assert_array_equal(out.view(np.int64), expected.view(np.int64))


@pytest.mark.parametrize("width", [1, 2, 3, 4, 5, 8])
def test_q_matrix_is_libsvms_kernel_in_float32(width):
    rng = np.random.default_rng(width)
    x = rng.normal(2.0, 0.5, (37, width))
    x_square = _libsvm_square(x)
    dot = np.array([[sum(a[c] * b[c] for c in range(width)) for b in x] for a in x])
    gamma = 0.7
    k = np.exp(-gamma * (x_square[:, None] + x_square[None, :] - 2.0 * dot)).astype(np.float32)
    q = q_matrix(x, x_square, gamma, 2 * x.shape[0])
    np.testing.assert_array_equal(q, np.block([[k, -k], [-k, k]]))
    np.testing.assert_array_equal(q, q.T)
    padded = q_matrix(x, x_square, gamma, 2 * x.shape[0] + 5)  # the solver's padded rows
    np.testing.assert_array_equal(padded[:, : 2 * x.shape[0]], q)
    assert not padded[:, 2 * x.shape[0] :].any()


@numba.njit
def _keys(a: float, b: float) -> tuple[int, int]:
    return _order_key(a), _order_key(b)


@given(st.lists(st.floats(allow_nan=False), min_size=2, max_size=2))
def test_order_keys_order_as_the_floats(pair):
    a, b = pair
    ka, kb = _keys(a, b)
    if a < b:
        assert ka < kb
    elif a > b:
        assert ka > kb
    elif not (a == 0.0 and b == 0.0):
        assert ka == kb


@pytest.mark.parametrize("window", [1, 2, 3, 4, 6])
def test_solver_equals_sklearn_at_other_windows_and_constants(window):
    from sklearn.svm import SVR

    rng = np.random.default_rng(100 + window)
    for k in range(40):
        c, epsilon = [(1.0, 0.1), (10.0, 0.01), (0.1, 0.0), (100.0, 0.5)][k % 4]
        stream = rng.normal(0.0, rng.uniform(0.1, 3.0), int(rng.integers(window + 2, 160)))
        x, y = training_pairs(stream, window)
        model = SVR(kernel="rbf", C=c, epsilon=epsilon, gamma="scale").fit(x, y)
        sv, coef, intercept, gamma = fit_rbf_svr(stream, window, c, epsilon, "scale")
        np.testing.assert_array_equal(sv, model.support_vectors_)
        np.testing.assert_allclose(coef, model.dual_coef_[0], rtol=0, atol=1e-12)
        assert intercept == pytest.approx(model.intercept_[0], abs=1e-12)
        assert solve_epsilon_svr(x, y, c, epsilon, gamma)[2] == model.n_iter_


@pytest.mark.parametrize("level", [1e9, 1e12, 1e15])
def test_raw_streams_of_large_magnitude_give_finite_fits(level):
    """libsvm's ``|a|^2 + |b|^2 - 2 a.b`` rounds to positive values here (scikit-learn's SVR
    then refuses the data: non-finite coefficients); ours clamps the kernel to at most 1
    (the previous transcription read past its table of powers of 2 and could crash)."""
    stream = level + 0.5 * np.random.default_rng(3).uniform(-1, 1, 100)
    x, y = training_pairs(stream, 5)
    coef, rho, _ = solve_epsilon_svr(x, y, 1.0, 0.1, 1.0 / (5 * x.var()))
    assert np.isfinite(coef).all()
    assert np.isfinite(rho)
    q = q_matrix(x, _libsvm_square(x), 1.0 / (5 * x.var()), 2 * x.shape[0])
    assert np.isfinite(q).all()
    assert np.abs(q).max() <= 1.0


def test_solver_equals_sklearn_on_a_large_problem():
    """The largest history (3,990 variables): shrinking runs every 1,000 iterations, with
    over a thousand swaps of Q's rows and columns (columns deferred to the end of each)."""
    from sklearn.svm import SVR

    stream = 2.0 + 0.5 * np.random.default_rng(4).uniform(-1, 1, 2000)
    x, y = training_pairs(stream, 5)
    model = SVR(kernel="rbf", C=1.0, epsilon=0.1, gamma="scale").fit(x, y)
    sv, coef, intercept, gamma = fit_rbf_svr(stream, 5, 1.0, 0.1, "scale")
    np.testing.assert_array_equal(sv, model.support_vectors_)
    np.testing.assert_allclose(coef, model.dual_coef_[0], rtol=0, atol=1e-12)
    assert intercept == pytest.approx(model.intercept_[0], abs=1e-12)
    assert solve_epsilon_svr(x, y, 1.0, 0.1, gamma)[2] == model.n_iter_ > 3 * 1000


def test_every_svr_fit_is_capped():
    rng = np.random.default_rng(1)
    x, y = training_pairs(rng.uniform(0, 1, 100), 5)
    coef, _, iterations = solve_epsilon_svr(x, y, 1e6, 0.0, 1e3, 1e-3, 50)
    assert iterations == 50
    assert np.isfinite(coef).all()
