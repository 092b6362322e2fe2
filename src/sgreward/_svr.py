"""Fitting the epsilon-SVR of Eqs. 5-6 without scikit-learn's per-call overhead.

``sklearn.svm.SVR.fit`` spends most of its ~0.6 ms on input validation for the paper's tiny
problems (95 samples of 5 features). :func:`fit_rbf_svr` runs the compiled transcription of
libsvm's solver in :mod:`sgreward._smo` instead, with ``SVR``'s defaults (``tol = 1e-3``,
shrinking) and ``gamma="scale"`` computed as scikit-learn computes it; the tests compare it
with ``SVR`` on 400 problems (``tests/test_engines.py``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sgreward._smo import fit_rbf_svr_compiled, scale_gamma

__all__ = ["SVRModel", "fit_rbf_svr", "rbf_gamma"]

FloatArray = NDArray[np.float64]
SVRModel = tuple[FloatArray, FloatArray, float, float]


def rbf_gamma(x: FloatArray, gamma: float | str) -> float:
    """The RBF coefficient scikit-learn uses: ``1 / (L var(X))`` for ``"scale"`` (1 if 0)."""
    if gamma != "scale":
        return float(gamma)
    return float(scale_gamma(np.ascontiguousarray(x, dtype=np.float64)))


def fit_rbf_svr(
    x: FloatArray, y: FloatArray, c: float, epsilon: float, gamma: float | str
) -> SVRModel:
    """Fit ``SVR(kernel="rbf", C=c, epsilon=epsilon, gamma=gamma)`` on ``(x, y)``.

    Args:
        x: Features, shape ``(n, L)``.
        y: Targets, shape ``(n,)``.
        c: Regularisation ``C``.
        epsilon: Tube width.
        gamma: RBF coefficient or ``"scale"``.

    Returns:
        ``(support_vectors (n_sv, L), dual_coef (n_sv,), intercept, gamma)``.
    """
    xc = np.ascontiguousarray(x, dtype=np.float64)
    g = rbf_gamma(xc, gamma)
    sv, coef, intercept = fit_rbf_svr_compiled(
        xc, np.ascontiguousarray(y, dtype=np.float64), float(c), float(epsilon), g
    )
    return sv, coef, float(intercept), g
