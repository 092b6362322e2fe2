"""Fitting the epsilon-SVR of Eqs. 5-6 with libsvm, without scikit-learn's per-call overhead.

``sklearn.svm.SVR.fit`` spends most of its ~0.6 ms on input validation for the paper's tiny
problems (95 samples of 5 features); libsvm itself needs ~0.08 ms. :func:`fit_rbf_svr` calls
the libsvm binding that scikit-learn ships (``sklearn.svm._libsvm.fit``) with exactly the
arguments ``SVR.fit`` passes, so the solution is the same, bit for bit (tested). That binding
is private: if its signature ever changes, the function falls back to the public ``SVR``
(same numbers, slower) instead of failing.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["SVRModel", "fit_rbf_svr", "rbf_gamma"]

FloatArray = NDArray[np.float64]
SVRModel = tuple[FloatArray, FloatArray, float, float]

_binding: Any = None
_use_binding = True


def rbf_gamma(x: FloatArray, gamma: float | str) -> float:
    """The RBF coefficient scikit-learn uses: ``1 / (L var(X))`` for ``"scale"`` (1 if 0)."""
    if gamma != "scale":
        return float(gamma)
    var = float(x.var())
    return 1.0 / (x.shape[1] * var) if var != 0.0 else 1.0


def _public_fit(x: FloatArray, y: FloatArray, c: float, epsilon: float, gamma: float) -> SVRModel:
    from sklearn.svm import SVR

    model = SVR(kernel="rbf", C=c, epsilon=epsilon, gamma=gamma).fit(x, y)
    return (
        np.ascontiguousarray(model.support_vectors_, dtype=np.float64),
        np.ascontiguousarray(model.dual_coef_[0], dtype=np.float64),
        float(model.intercept_[0]),
        gamma,
    )


def fit_rbf_svr(
    x: FloatArray, y: FloatArray, c: float, epsilon: float, gamma: float | str
) -> SVRModel:
    """Fit ``SVR(kernel="rbf", C=c, epsilon=epsilon, gamma=gamma)`` on ``(x, y)``.

    Args:
        x: Features, shape ``(n, L)``, C-contiguous float64.
        y: Targets, shape ``(n,)``.
        c: Regularisation ``C``.
        epsilon: Tube width.
        gamma: RBF coefficient or ``"scale"``.

    Returns:
        ``(support_vectors (n_sv, L), dual_coef (n_sv,), intercept, gamma)``.
    """
    global _binding, _use_binding
    g = rbf_gamma(x, gamma)
    if _use_binding:
        try:
            if _binding is None:
                from sklearn.svm import _libsvm

                _libsvm.set_verbosity_wrap(0)
                _binding = _libsvm
            out = _binding.fit(
                np.ascontiguousarray(x, dtype=np.float64),
                np.ascontiguousarray(y, dtype=np.float64),
                svm_type=3,  # epsilon-SVR, as SVR.fit passes
                sample_weight=np.empty(0),
                class_weight=np.empty(0),
                kernel="rbf",
                C=float(c),
                nu=0.5,
                probability=False,
                degree=3,
                shrinking=True,
                tol=1e-3,
                cache_size=200.0,
                coef0=0.0,
                gamma=g,
                epsilon=float(epsilon),
                max_iter=-1,
                random_seed=0,
            )
        except (ImportError, AttributeError, TypeError, ValueError):
            _use_binding = False
        else:
            sv, coef, intercept = out[1], out[3], out[4]
            return (
                np.ascontiguousarray(sv, dtype=np.float64),
                np.ascontiguousarray(coef[0], dtype=np.float64),
                float(intercept[0]),
                g,
            )
    return _public_fit(x, y, c, epsilon, g)
