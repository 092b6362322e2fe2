"""Input predictors for the predictability indicator (Eqs. 5-6).

A predictor forecasts a sensor's next input from the ``window`` inputs before it. It is
refit at the start of every action on the (window, next input) pairs of the sensor's last
``history`` inputs, then predicts a batch of windows. Predictors work on range-scaled
values (``(x - min) / (max - min)``, see :class:`~sgreward.core.sensor.SensorState`), so their
hyper-parameters do not depend on a sensor's units.

* :class:`SVRPredictor`: the paper's, epsilon-SVR with an RBF kernel (Eq. 6:
  ``f = w^T phi + b``), fitted by a compiled transcription of libsvm's solver that gives
  scikit-learn's ``SVR`` solution; its prediction evaluates the fitted RBF expansion in
  compiled code, row by row, so a batch and a single window give bit-identical predictions.
* :class:`LinearARPredictor`: a ridge-regularised linear autoregression, for users without
  the compute for an SVR.
* :class:`LastValuePredictor`: predicts the last input; needs no fit.
"""

from __future__ import annotations

import copy
import math
from collections import OrderedDict
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from sgreward._jit import jit
from sgreward._types import FloatArray
from sgreward._validation import check_integer, check_number, config_error
from sgreward.core.svr import MAX_SVR_ITERATIONS
from sgreward.core.svr_fit import SVRModel, fit_rbf_svr

__all__ = [
    "MAX_SVR_ITERATIONS",
    "PREDICTORS",
    "LastValuePredictor",
    "LinearARPredictor",
    "Predictor",
    "PredictorSpec",
    "SVRPredictor",
    "rbf_predict",
    "rbf_predict_stream",
    "sliding_windows",
    "training_pairs",
]

PredictorKind = Literal["svr", "linear", "last"]


@lru_cache(maxsize=64)
def _window_index(n_windows: int, window: int) -> NDArray[np.intp]:
    index = np.arange(n_windows)[:, None] + np.arange(window)[None, :]
    index.setflags(write=False)
    return index


def sliding_windows(stream: FloatArray, window: int) -> FloatArray:
    """All windows of ``window`` consecutive inputs: ``(n,) -> (n - L + 1, L)``, a copy."""
    n_windows = stream.shape[0] - window + 1
    if n_windows <= 0:
        return np.empty((0, window))
    return stream[_window_index(n_windows, window)]


def training_pairs(stream: FloatArray, window: int) -> tuple[FloatArray, FloatArray]:
    """The (window, next input) pairs of a 1-D stream.

    Args:
        stream: Inputs, oldest first, shape ``(n,)``.
        window: Number ``L`` of inputs in a feature window.

    Returns:
        ``(X, y)`` of shapes ``(n - L, L)`` and ``(n - L,)``; empty when ``n <= L``.
    """
    if stream.shape[0] <= window:
        return np.empty((0, window)), np.empty(0)
    return sliding_windows(stream[:-1], window), stream[window:].copy()


@jit
def rbf_predict(
    windows: NDArray[np.float64],
    sv: NDArray[np.float64],
    coef: NDArray[np.float64],
    intercept: float,
    gamma: float,
) -> NDArray[np.float64]:
    """Eq. 6 with an RBF kernel: ``sum_k coef_k exp(-gamma |w - sv_k|^2) + b`` per row.

    Args:
        windows: Shape ``(n, L)``.
        sv: Support vectors, shape ``(n_sv, L)``.
        coef: Dual coefficients, shape ``(n_sv,)``.
        intercept: ``b``.
        gamma: The RBF coefficient.

    Returns:
        Predictions, shape ``(n,)``; each row is computed independently of the others.
    """
    out = np.empty(windows.shape[0])
    for i in range(windows.shape[0]):
        acc = 0.0
        for q in range(sv.shape[0]):
            dist = 0.0
            for col in range(sv.shape[1]):
                t = windows[i, col] - sv[q, col]
                dist += t * t
            acc += coef[q] * math.exp(-gamma * dist)
        out[i] = acc + intercept
    return out


@jit
def rbf_predict_stream(
    stream: NDArray[np.float64],
    window: int,
    lo: float,
    span: float,
    sv: NDArray[np.float64],
    coef: NDArray[np.float64],
    intercept: float,
    gamma: float,
    out: NDArray[np.float64],
    first: int,
) -> None:
    """:func:`rbf_predict` over every window of a raw stream, scaling on the fly.

    Writes ``out[first + i] = lo + span * f((stream[i : i + L] - lo) / span)``: the same
    operations, in the same order, as scaling the windows and calling :func:`rbf_predict`.

    Args:
        stream: Raw inputs, shape ``(n,)``; window ``i`` is ``stream[i : i + L]``.
        window: ``L``.
        lo: The sensor's minimum (scaling offset).
        span: The sensor's range (scaling factor).
        sv: Support vectors, shape ``(n_sv, L)``, scaled units.
        coef: Dual coefficients, shape ``(n_sv,)``.
        intercept: ``b``.
        gamma: The RBF coefficient.
        out: Predictions, raw units, written from index ``first``.
        first: Index in ``out`` of window 0.
    """
    for i in range(stream.shape[0] - window + 1):
        if i > 0:  # a window equal to the one before has the same prediction (same ops)
            same = True
            for col in range(window):
                if stream[i + col] != stream[i - 1 + col]:
                    same = False
                    break
            if same:
                out[first + i] = out[first + i - 1]
                continue
        acc = 0.0
        for q in range(sv.shape[0]):
            dist = 0.0
            for col in range(window):
                t = (stream[i + col] - lo) / span - sv[q, col]
                dist += t * t
            acc += coef[q] * math.exp(-gamma * dist)
        out[first + i] = lo + span * (acc + intercept)


@runtime_checkable
class Predictor(Protocol):
    """What the predictability indicator needs from a predictor."""

    @property
    def window(self) -> int:
        """Number ``L`` of past inputs a prediction uses."""
        ...

    @property
    def fitted(self) -> bool:
        """Whether :meth:`predict` may be called."""
        ...

    def fit(self, stream: FloatArray) -> None:
        """Fit on the (window, next input) pairs of ``stream`` (shape ``(n,)``, scaled).

        With fewer than ``window + 1`` inputs there is nothing to learn from and the
        predictor stays unfitted (the indicator is then neutral, ``E_P = 1``).
        """
        ...

    def predict(self, windows: FloatArray) -> FloatArray:
        """Predict the input following each window: ``(n, window) -> (n,)``, scaled."""
        ...


class SVRPredictor:
    """The paper's predictor: epsilon-SVR with an RBF kernel (Eqs. 5-6).

    Fitting runs a compiled transcription of libsvm's solver with ``SVR``'s defaults
    (:mod:`sgreward.core.svr`, tested against ``sklearn.svm.SVR``); a fit whose training data
    equal one of the last ``cache_size`` fits' reuses that model, since the solution is
    deterministic (a sensor whose inputs repeat, like the
    paper's temperature and collision sensors, rarely needs a new fit). Prediction
    evaluates ``sum_k alpha_k exp(-gamma |x - sv_k|^2) + b`` in compiled code, row by row.

    Args:
        window: Feature window ``L`` (>= 1).
        c: Regularisation ``C`` (> 0).
        epsilon: Width of the insensitive tube (>= 0), in range-scaled units.
        gamma: RBF coefficient (> 0) or ``"scale"`` (scikit-learn's ``1 / (L var(X))``).
        cache_size: Number of recent fits kept for reuse (>= 0).
    """

    def __init__(
        self,
        window: int = 5,
        c: float = 1.0,
        epsilon: float = 0.1,
        gamma: float | str = "scale",
        cache_size: int = 8,
    ):
        self._window = window
        self.c = c
        self.epsilon = epsilon
        self.gamma = gamma
        self.cache_size = cache_size
        self._cache: OrderedDict[bytes, SVRModel] = OrderedDict()
        self._sv: FloatArray = np.empty((0, window))
        self._coef: FloatArray = np.empty(0)
        self._intercept = 0.0
        self._gamma = 1.0
        self._fitted = False

    @property
    def window(self) -> int:
        """Feature window ``L``."""
        return self._window

    @property
    def fitted(self) -> bool:
        """Whether the predictor has been fitted."""
        return self._fitted

    def fit(self, stream: FloatArray) -> None:
        """Fit the SVR on the (window, next) pairs of ``stream`` (see :class:`Predictor`)."""
        if stream.shape[0] <= self._window:  # no (window, next) pair yet
            return
        key = np.ascontiguousarray(stream, dtype=np.float64).tobytes()
        model = self._cache.get(key)
        if model is None:
            model = fit_rbf_svr(stream, self._window, self.c, self.epsilon, self.gamma)
            if self.cache_size > 0:
                self._cache[key] = model
                if len(self._cache) > self.cache_size:
                    self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        self._sv, self._coef, self._intercept, self._gamma = model
        self._fitted = True

    def predict(self, windows: FloatArray) -> FloatArray:
        """Evaluate Eq. 6 for each window: ``(n, L) -> (n,)``."""
        w = np.ascontiguousarray(windows, dtype=np.float64)
        return rbf_predict(w, self._sv, self._coef, self._intercept, self._gamma)

    def predict_stream(
        self, stream: FloatArray, lo: float, span: float, out: FloatArray, first: int
    ) -> None:
        """Predict every window of a raw stream into ``out[first:]`` (raw units).

        Equivalent, bit for bit, to scaling ``sliding_windows(stream, L)`` by ``(lo, span)``,
        calling :meth:`predict` and unscaling; used by the sensor's hot path.
        """
        rbf_predict_stream(
            stream,
            self._window,
            lo,
            span,
            self._sv,
            self._coef,
            self._intercept,
            self._gamma,
            out,
            first,
        )

    def __deepcopy__(self, memo: dict[int, object]) -> SVRPredictor:
        # Fitted models are never modified in place, so copies may share them.
        new = copy.copy(self)
        new._cache = OrderedDict(self._cache)
        return new


class LinearARPredictor:
    """Ridge-regularised linear autoregression ``f = a^T x + b``; cheap, closed form.

    Args:
        window: Feature window ``L`` (>= 1).
        ridge: L2 penalty on ``a`` (>= 0), in range-scaled units.
    """

    def __init__(self, window: int = 5, ridge: float = 1e-3):
        self._window = window
        self.ridge = ridge
        self._coef: FloatArray = np.zeros(window)
        self._intercept = 0.0
        self._fitted = False

    @property
    def window(self) -> int:
        """Feature window ``L``."""
        return self._window

    @property
    def fitted(self) -> bool:
        """Whether the predictor has been fitted."""
        return self._fitted

    def fit(self, stream: FloatArray) -> None:
        """Solve the ridge normal equations on the (window, next) pairs of ``stream``."""
        x, y = training_pairs(stream, self._window)
        if y.shape[0] == 0:
            return
        x_mean, y_mean = x.mean(axis=0), y.mean()
        xc, yc = x - x_mean, y - y_mean
        gram = xc.T @ xc + self.ridge * np.eye(self._window)
        # Least squares rather than a plain solve: with ridge = 0 and a constant stream the
        # normal equations are singular, and the minimum-norm solution is the right one.
        self._coef = np.linalg.lstsq(gram, xc.T @ yc, rcond=None)[0]
        self._intercept = float(y_mean - x_mean @ self._coef)
        self._fitted = True

    def predict(self, windows: FloatArray) -> FloatArray:
        """Evaluate ``a^T x + b`` for each window: ``(n, L) -> (n,)``."""
        w = np.asarray(windows, dtype=np.float64)
        return np.asarray((w * self._coef).sum(axis=-1) + self._intercept, dtype=np.float64)


class LastValuePredictor:
    """Predicts that the next input equals the last one; always fitted, never trained.

    Args:
        window: Feature window ``L`` (>= 1); only the last input of a window is used.
    """

    def __init__(self, window: int = 1):
        self._window = window

    @property
    def window(self) -> int:
        """Feature window ``L``."""
        return self._window

    @property
    def fitted(self) -> bool:
        """Always true."""
        return True

    def fit(self, stream: FloatArray) -> None:
        """Nothing to fit."""

    def predict(self, windows: FloatArray) -> FloatArray:
        """The last input of each window: ``(n, L) -> (n,)``."""
        return np.asarray(np.asarray(windows, dtype=np.float64)[:, -1], dtype=np.float64)


PREDICTORS: tuple[str, ...] = ("svr", "linear", "last")
#: Largest ``history``: the SVR solver holds a ``history x history`` kernel matrix.
MAX_HISTORY = 2000


@dataclass(frozen=True)
class PredictorSpec:
    """Settings of a sensor's input predictor (Eqs. 5-6), validated on construction.

    Attributes:
        kind: ``"svr"`` (the paper's), ``"linear"`` or ``"last"``.
        window: Feature window ``L``: the number of past inputs a prediction uses.
        history: ``H``, the number of most recent inputs the predictor is refit on at the
            start of every action; must exceed ``window``.
        c: SVR regularisation ``C``.
        epsilon: SVR tube width, range-scaled units.
        gamma: SVR RBF coefficient, or ``"scale"``.
        ridge: L2 penalty of the linear predictor.
    """

    kind: PredictorKind = "svr"
    window: int = 5
    history: int = 100
    c: float = 1.0
    epsilon: float = 0.1
    gamma: float | str = "scale"
    ridge: float = 1e-3

    def __post_init__(self) -> None:
        owner = "PredictorSpec"
        if self.kind not in PREDICTORS:
            raise config_error(
                owner, "kind", f"kind must be one of {', '.join(PREDICTORS)}, got {self.kind!r}"
            )
        check_integer(owner, "window", self.window, ge=1, le=1000, why="features per sample")
        check_integer(
            owner, "history", self.history, ge=1, le=MAX_HISTORY, why="the SVR's kernel is H x H"
        )
        if self.history <= self.window:
            raise config_error(
                owner, "history", f"history must be > window ({self.window}), got {self.history}"
            )
        check_number(owner, "c", self.c, gt=0, le=1e6, why="the solver's iterations grow with C")
        check_number(owner, "epsilon", self.epsilon, ge=0, le=1e12, why="the tube's width")
        if self.gamma != "scale":
            if isinstance(self.gamma, str):
                raise config_error(
                    owner, "gamma", f"gamma must be a number or 'scale', got {self.gamma!r}"
                )
            check_number(owner, "gamma", self.gamma, gt=0, le=1e12, why="the RBF coefficient")
        check_number(owner, "ridge", self.ridge, ge=0, le=1e12, why="the L2 penalty")

    def build(self) -> Predictor:
        """A fresh, unfitted predictor with these settings."""
        if self.kind == "svr":
            return SVRPredictor(self.window, self.c, self.epsilon, self.gamma)
        if self.kind == "linear":
            return LinearARPredictor(self.window, self.ridge)
        return LastValuePredictor(self.window)
