"""The compiled libsvm transcription's parts (``sgreward.core.svr``, ``sgreward.core.rbf``).

``tests/test_engines.py`` holds the whole solver to scikit-learn at the paper's window
(L = 5); here are its pieces, and the other widths the kernel's loops treat apart.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sgreward.core.predictors import training_pairs
from sgreward.core.rbf import exp_float32, exp_neg, q_matrix
from sgreward.core.svr import _order_key, solve_epsilon_svr
from sgreward.core.svr_fit import fit_rbf_svr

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


def _ulps(ours: np.ndarray, libm: np.ndarray) -> float:
    return float(np.max(np.abs(ours - libm) / np.spacing(libm)))


def test_exp_neg_is_within_one_ulp_of_libm():
    assert _ulps(_exp_all(_ARGS), np.exp(_ARGS)) <= 1.0


def test_the_fused_exponential_rounds_to_libm_in_float32():
    """The kernel's FMA-compiled exponential: float32 entries equal float32(libm exp)."""
    out = np.empty(_ARGS.shape[0], dtype=np.float32)
    exp_float32(_ARGS, out)
    np.testing.assert_array_equal(out, np.exp(_ARGS).astype(np.float32))


@pytest.mark.parametrize("width", [1, 2, 3, 4, 5, 8])
def test_q_matrix_is_libsvms_kernel_in_float32(width):
    rng = np.random.default_rng(width)
    x = rng.normal(2.0, 0.5, (37, width))
    x_square = np.array([sum(row[c] * row[c] for c in range(width)) for row in x])
    dot = np.array([[sum(a[c] * b[c] for c in range(width)) for b in x] for a in x])
    gamma = 0.7
    k = np.exp(-gamma * (x_square[:, None] + x_square[None, :] - 2.0 * dot)).astype(np.float32)
    q = q_matrix(x, x_square, gamma)
    np.testing.assert_array_equal(q, np.block([[k, -k], [-k, k]]))
    np.testing.assert_array_equal(q, q.T)


@given(st.lists(st.floats(allow_nan=False), min_size=2, max_size=2))
def test_order_keys_order_as_the_floats(pair):
    a, b = pair

    @numba.njit
    def keys(a: float, b: float) -> tuple[int, int]:
        return _order_key(a), _order_key(b)

    ka, kb = keys(a, b)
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
