"""Fitting the epsilon-SVR of Eqs. 5-6 without scikit-learn's per-call overhead.

``sklearn.svm.SVR.fit`` spends most of its ~0.6 ms on input validation for the paper's tiny
problems (95 samples of 5 features). :func:`fit_rbf_svr` runs the compiled transcription of
libsvm's solver in :mod:`sgreward.core.svr` instead, with ``SVR``'s defaults (``tol = 1e-3``,
shrinking) and ``gamma="scale"`` computed as scikit-learn computes it; the tests compare it
with ``SVR`` on 400 problems (``tests/test_engines.py``). The compiled experiment loop
calls the same :func:`sgreward.core.svr.fit_rbf_svr_stream`.
"""

from __future__ import annotations

import numpy as np

from sgreward._types import FloatArray
from sgreward.core.svr import SCALE, fit_rbf_svr_stream

__all__ = ["SVRModel", "fit_rbf_svr"]

SVRModel = tuple[FloatArray, FloatArray, float, float]


def fit_rbf_svr(
    stream: FloatArray, window: int, c: float, epsilon: float, gamma: float | str
) -> SVRModel:
    """``SVR(kernel="rbf", C=c, epsilon=epsilon, gamma=gamma)`` on a stream's training pairs.

    Args:
        stream: Range-scaled inputs, oldest first, shape ``(n,)`` with ``n > window``; the
            pairs are those of :func:`sgreward.core.predictors.training_pairs`.
        window: ``L``.
        c: Regularisation ``C``.
        epsilon: Tube width.
        gamma: RBF coefficient or ``"scale"``.

    Returns:
        ``(support_vectors (n_sv, L), dual_coef (n_sv,), intercept, gamma)``.
    """
    sv, coef, intercept, g = fit_rbf_svr_stream(
        np.ascontiguousarray(stream, dtype=np.float64),
        int(window),
        float(c),
        float(epsilon),
        SCALE if gamma == "scale" else float(gamma),
    )
    return sv, coef, float(intercept), float(g)
