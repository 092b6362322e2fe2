"""The input predictors as estimators (Eqs. 5-6), scikit-learn style: ``fit``, ``predict``.

Each estimator holds only its own parameters and fits with the generator's compiled code
(:func:`sgreward.core.predictors.fit_predictor`, :func:`~sgreward.core.predictors.
predict_windows`), so it predicts exactly what a generator predicts. Fitted attributes end
in ``_``; predicting before ``fit`` raises :class:`~sgreward.errors.NotFittedError`
(except for :class:`LastValuePredictor`, which learns nothing).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from sgreward._types import FloatArray
from sgreward._validation import config_error
from sgreward.core._svr_estimator import SCALE
from sgreward.core.predictors import (
    KIND_CODES,
    PredictorSpec,
    fit_predictor,
    kind_switches,
    predict_windows,
    sliding_windows,
)
from sgreward.errors import NotFittedError

__all__ = [
    "LastValuePredictor",
    "LinearARPredictor",
    "Predictor",
    "SVRPredictor",
    "estimator_for",
]


@runtime_checkable
class Predictor(Protocol):
    """What an input predictor offers (the estimators below)."""

    @property
    def window(self) -> int:
        """Number ``L`` of past inputs a prediction uses."""
        ...

    def fit(self, stream: FloatArray) -> Predictor:
        """Fit on the (window, next input) pairs of ``stream`` (shape ``(n,)``, scaled)."""
        ...

    def predict(self, windows: FloatArray) -> FloatArray:
        """Predict the input following each window: ``(n, window) -> (n,)``, scaled."""
        ...


class _Estimator:
    """An estimator over the compiled fit and prediction of one predictor kind."""

    kind = "last"

    def __init__(self, window: int):
        self.window = window

    def _constants(self) -> tuple[float, float, float, float]:
        """``(C, epsilon, gamma, ridge)`` for :func:`fit_predictor` (the kind reads its own)."""
        return 1.0, 0.0, 1.0, 0.0

    def fit(self, stream: FloatArray) -> _Estimator:
        """Fit on the (window, next) pairs of ``stream``; needs ``len(stream) > window``.

        Returns:
            The estimator, with ``support_`` (the stream), ``coef_`` and ``index_`` (the
            coefficients, and for the SVR the support vectors' pair indices), ``intercept_``
            and ``gamma_`` set.
        """
        x = np.ascontiguousarray(stream, dtype=np.float64)
        if x.ndim != 1 or x.shape[0] <= self.window:
            raise config_error(
                type(self).__name__,
                "stream",
                f"fit needs a 1-D stream longer than window ({self.window}), got {x.shape}",
            )
        size = max(x.shape[0] - self.window, self.window)
        coef, index = np.zeros(size), np.zeros(size, dtype=np.int64)
        code = KIND_CODES[self.kind]
        self.intercept_, self.gamma_, n_terms = fit_predictor(
            code, x, self.window, *self._constants(), coef, index, *kind_switches([code])[:2]
        )
        self.support_ = x
        self.coef_, self.index_ = coef[:n_terms].copy(), index[:n_terms].copy()
        return self

    def _fitted(self) -> tuple[FloatArray, FloatArray, np.ndarray, float, float]:
        """``(support, coef, index, intercept, gamma)`` of the fit."""
        if not hasattr(self, "coef_"):
            raise NotFittedError(
                f"this {type(self).__name__} is not fitted yet; call fit(stream) first"
            )
        return self.support_, self.coef_, self.index_, self.intercept_, self.gamma_

    def predict(self, windows: FloatArray) -> FloatArray:
        """Eq. 6 for each window: ``(n, L) -> (n,)``, in the units of the fitted stream.

        Raises:
            NotFittedError: Before :meth:`fit`.
        """
        w = np.ascontiguousarray(windows, dtype=np.float64)
        support, coef, index, b, g = self._fitted()
        code = KIND_CODES[self.kind]
        svr = kind_switches([code])[0]
        return predict_windows(code, w, support, coef, index, coef.shape[0], b, g, svr)


class SVRPredictor(_Estimator):
    """The paper's predictor: epsilon-SVR with an RBF kernel (Eqs. 5-6).

    Args:
        window: Feature window ``L`` (>= 1).
        c: Regularisation ``C`` (> 0).
        epsilon: Width of the insensitive tube (>= 0), in the stream's units.
        gamma: RBF coefficient (> 0) or ``"scale"`` (scikit-learn's ``1 / (L var(X))``).
    """

    kind = "svr"

    def __init__(
        self, window: int = 5, c: float = 1.0, epsilon: float = 0.1, gamma: float | str = "scale"
    ):
        super().__init__(window)
        self.c, self.epsilon, self.gamma = c, epsilon, gamma

    def _constants(self) -> tuple[float, float, float, float]:
        gamma = SCALE if self.gamma == "scale" else float(self.gamma)
        return self.c, self.epsilon, gamma, 0.0

    @property
    def support_vectors_(self) -> FloatArray:
        """The windows that are support vectors, shape ``(n_sv, L)``, in sample order."""
        support, _, index, _, _ = self._fitted()
        vectors: FloatArray = sliding_windows(support[:-1], self.window)[index]
        return vectors

    @property
    def dual_coef_(self) -> FloatArray:
        """The support vectors' dual coefficients, shape ``(n_sv,)``."""
        coef: FloatArray = self._fitted()[1]
        return coef


class LinearARPredictor(_Estimator):
    """Ridge-regularised linear autoregression ``f = a^T x + b``; cheap, closed form.

    Args:
        window: Feature window ``L`` (>= 1).
        ridge: L2 penalty on ``a`` (>= 0), in the stream's units.
    """

    kind = "linear"

    def __init__(self, window: int = 5, ridge: float = 1e-3):
        super().__init__(window)
        self.ridge = ridge

    def _constants(self) -> tuple[float, float, float, float]:
        return 1.0, 0.0, 1.0, self.ridge


class LastValuePredictor(_Estimator):
    """Predicts that the next input equals the last one; fitting learns nothing.

    Args:
        window: Feature window ``L`` (>= 1); only the last input of a window is used.
    """

    kind = "last"

    def __init__(self, window: int = 1):
        super().__init__(window)

    def _fitted(self) -> tuple[FloatArray, FloatArray, np.ndarray, float, float]:
        """Nothing to fit: predicts without :meth:`fit`."""
        return np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64), 0.0, 0.0


def estimator_for(spec: PredictorSpec) -> Predictor:
    """A fresh, unfitted estimator with the settings of ``spec``."""
    if spec.kind == "svr":
        return SVRPredictor(spec.window, spec.c, spec.epsilon, spec.gamma)
    if spec.kind == "linear":
        return LinearARPredictor(spec.window, spec.ridge)
    return LastValuePredictor(spec.window)
