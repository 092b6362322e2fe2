"""Input predictors for the predictability indicator (Eqs. 5-6).

A predictor forecasts a sensor's next input from the ``window`` inputs before it. The
generator refits it at the start of every action on the (window, next input) pairs of the
sensor's last ``history`` inputs, then predicts every input of the action. It works on
range-scaled values (``(x - min) / (max - min)``), so its hyper-parameters do not depend on
a sensor's units, or on the sensor's own values (``units = "raw"``).

Three kinds, in one pair of compiled kernels (:func:`fit_predictor`, :func:`predict_stream`)
that the generator step (:mod:`sgreward.core.state`) and the estimators below share:

* ``"svr"``, the paper's: epsilon-SVR with an RBF kernel (Eq. 6: ``f = w^T phi + b``),
  fitted by a compiled transcription of libsvm's solver that gives scikit-learn's ``SVR``
  solution (:mod:`sgreward.core._svr_solver`); its support vectors are windows of the stream, so
  a fit keeps only the stream and one dual coefficient per pair;
* ``"linear"``: a ridge-regularised linear autoregression, for users without the compute
  for an SVR;
* ``"last"``: predicts the last input; needs no fit.

:class:`SVRPredictor`, :class:`LinearARPredictor` and :class:`LastValuePredictor` are the
same predictors as scikit-learn-style estimators (``fit`` returns the estimator, learned
state in attributes with a trailing underscore).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from sgreward._jit import jit
from sgreward._types import FloatArray
from sgreward._validation import check_choice, check_integer, check_number, config_error
from sgreward.core._rbf_kernel import rbf_expansion
from sgreward.core._svr_estimator import SCALE, fit_svr_stream
from sgreward.core._svr_solver import MAX_SVR_ITERATIONS
from sgreward.core.linear_solver import fit_linear

__all__ = [
    "FIT_ON",
    "KIND_CODES",
    "MAX_HISTORY",
    "MAX_SVR_ITERATIONS",
    "PREDICTORS",
    "UNITS",
    "KindSwitches",
    "PredictorSpec",
    "fit_predictor",
    "kind_switches",
    "predict_stream",
    "predict_windows",
    "sliding_windows",
    "training_pairs",
]

PredictorKind = Literal["svr", "linear", "last"]
PREDICTORS: tuple[str, ...] = ("svr", "linear", "last")
#: What a predictor is fitted on (a reading of the paper, see the docs): ``"history"``, the
#: last ``H`` inputs, once at the start of every action; ``"action"``, the current action's
#: own inputs ``t_1 .. t_{n-1}``, again before every input ``t_n`` (the text's wording).
FIT_ON: tuple[str, ...] = ("history", "action")
Units = Literal["range", "raw"]
#: What a predictor's data are: ``(x - min) / (max - min)`` or the sensor's own values.
UNITS: tuple[str, ...] = ("range", "raw")
#: The kinds' codes in the compiled kernels.
KIND_CODES: dict[str, int] = {"svr": 0, "linear": 1, "last": 2}
_SVR, _LINEAR, _LAST = 0, 1, 2

#: The kernels' compile switches ``(svr, linear, own)``: ``None`` leaves that code out (numba
#: prunes a branch on a ``None`` argument before typing it), ``True`` compiles it in. ``own``:
#: predictors fitted on the action's own inputs (``fit_on = "action"``).
KindSwitches = tuple[bool | None, bool | None, bool | None]


def kind_switches(kinds: Iterable[int], own: bool = False) -> KindSwitches:
    """The :data:`KindSwitches` of these :data:`KIND_CODES` (``own``: see the switches)."""
    codes = set(kinds)
    return (
        True if _SVR in codes else None,
        True if _LINEAR in codes else None,
        True if own else None,
    )


#: Largest ``history``: the SVR solver holds a ``2 history x 2 history`` float32 matrix
#: (64 MB at 2000).
MAX_HISTORY = 2000


def sliding_windows(stream: FloatArray, window: int) -> FloatArray:
    """All windows of ``window`` consecutive inputs: ``(n,) -> (n - L + 1, L)``, a copy."""
    if stream.shape[0] < window:
        return np.empty((0, window))
    return np.lib.stride_tricks.sliding_window_view(stream, window).copy()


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


# ---------------------------------------------------------------------- the kernels
@jit(inline=True)
def fit_predictor(
    kind: int,
    scaled: NDArray[np.float64],
    window: int,
    c: float,
    epsilon: float,
    gamma: float,
    ridge: float,
    coef: NDArray[np.float64],
    index: NDArray[np.int64],
    svr: bool | None,
    linear: bool | None,
) -> tuple[float, float, int]:
    """Fit a predictor on the (window, next) pairs of ``scaled`` (Eqs. 5-6).

    Args:
        kind: :data:`KIND_CODES` of ``"svr"``, ``"linear"`` or ``"last"``.
        scaled: Range-scaled inputs, oldest first, shape ``(n,)`` with ``n > window``.
        window: ``L``.
        c: SVR ``C``.
        epsilon: SVR tube width.
        gamma: SVR RBF coefficient, or :data:`sgreward.core._svr_estimator.SCALE`.
        ridge: Linear L2 penalty.
        coef: Output: the SVR's support vectors' dual coefficients, or the linear ``a``.
        index: Output: the SVR's support vectors' pair indices (support vector ``k`` is the
            window ``scaled[index[k] : index[k] + L]``).
        svr: :data:`KindSwitches`: ``None`` compiles no SVR (``kind`` must not be it).
        linear: Likewise for the linear predictor.

    Returns:
        ``(intercept, gamma, n_terms)``: ``gamma`` as used (0 for the other kinds) and the
        number of entries of ``coef`` in use (support vectors, or ``L``).
    """
    if svr is not None:  # noqa: SIM102  (numba prunes this branch only when nested)
        if kind == _SVR:
            return fit_svr_stream(scaled, window, c, epsilon, gamma, coef, index)
    if linear is not None:  # noqa: SIM102
        if kind == _LINEAR:
            return fit_linear(scaled, window, ridge, coef), 0.0, window
    return 0.0, 0.0, 0


@jit
def predict_stream(
    kind: int,
    stream: NDArray[np.float64],
    window: int,
    lo: float,
    span: float,
    support: NDArray[np.float64],
    coef: NDArray[np.float64],
    index: NDArray[np.int64],
    n_terms: int,
    intercept: float,
    gamma: float,
    out: NDArray[np.float64],
    first: int,
    svr: bool | None,
) -> None:
    """Eq. 6 for every window of a raw stream, in raw units.

    ``out[first + i]`` is the predicted input after ``stream[i : i + L]``. Each window is
    scaled as ``(x - lo) / span`` and the prediction unscaled (with
    ``lo = 0, span = 1`` the stream is used as it is). The SVR's are made by
    :func:`_predict_svr_stream`.

    Args:
        kind: :data:`KIND_CODES` of the predictor.
        stream: Inputs, shape ``(n,)``; window ``i`` is ``stream[i : i + L]``.
        window: ``L``.
        lo: Scaling offset (the sensor's ``min``).
        span: Scaling factor (the sensor's range).
        support: The scaled stream the SVR was fitted on.
        coef: The fit's coefficients (:func:`fit_predictor`).
        index: The SVR's support vectors' pair indices (:func:`fit_predictor`).
        n_terms: Entries of ``coef`` in use.
        intercept: The fit's ``b``.
        gamma: The SVR's RBF coefficient.
        out: Predictions, written from index ``first``.
        first: Index in ``out`` of window 0.
        svr: ``None`` compiles no SVR (:data:`KindSwitches`; ``kind`` must not be it).
    """
    n_windows = stream.shape[0] - window + 1
    if n_windows <= 0:
        return
    if kind != _SVR:  # a window's own operations, nothing allocated (the RL step's path)
        for i in range(n_windows):
            if kind == _LAST:
                out[first + i] = lo + span * ((stream[i + window - 1] - lo) / span)
                continue
            acc = 0.0  # a^T w
            for col in range(window):
                acc += coef[col] * ((stream[i + col] - lo) / span)
            out[first + i] = lo + span * (acc + intercept)
        return
    if svr is not None:  # noqa: SIM102  (numba prunes this branch only when nested)
        if kind == _SVR:
            _predict_svr_stream(
                stream, window, lo, span, support, coef, index, n_terms, intercept, gamma,
                out, first,
            )  # fmt: skip


@jit
def _predict_svr_stream(
    stream: NDArray[np.float64],
    window: int,
    lo: float,
    span: float,
    support: NDArray[np.float64],
    coef: NDArray[np.float64],
    index: NDArray[np.int64],
    n_terms: int,
    intercept: float,
    gamma: float,
    out: NDArray[np.float64],
    first: int,
) -> None:
    """:func:`predict_stream` for the SVR (a repeated window copies the prediction)."""
    n_windows = stream.shape[0] - window + 1
    distinct = np.empty(n_windows, dtype=np.int64)
    repeat = np.zeros(n_windows, dtype=np.bool_)
    m = 0
    for i in range(n_windows):
        if i > 0:
            same = True
            for col in range(window):
                if stream[i + col] != stream[i - 1 + col]:
                    same = False
                    break
            if same:
                repeat[i] = True
                continue
        distinct[m] = i
        m += 1
    scaled = np.empty(stream.shape[0])
    for t in range(stream.shape[0]):
        scaled[t] = (stream[t] - lo) / span
    values = np.empty(m)
    svt = np.empty((window, n_terms))  # the support vectors by column
    for q in range(n_terms):
        for col in range(window):
            svt[col, q] = support[index[q] + col]
    rbf_expansion(scaled, distinct[:m], window, svt, coef, gamma, values)
    for k in range(m):
        out[first + distinct[k]] = lo + span * (values[k] + intercept)
    for i in range(1, n_windows):
        if repeat[i]:
            out[first + i] = out[first + i - 1]


@jit
def predict_windows(
    kind: int,
    windows: NDArray[np.float64],
    support: NDArray[np.float64],
    coef: NDArray[np.float64],
    index: NDArray[np.int64],
    n_terms: int,
    intercept: float,
    gamma: float,
    svr: bool | None,
) -> NDArray[np.float64]:
    """:func:`predict_stream` on each row of ``windows`` ``(n, L)``, a stream of one window."""
    out = np.empty(windows.shape[0])
    for r in range(windows.shape[0]):
        row = np.ascontiguousarray(windows[r])
        predict_stream(
            kind, row, windows.shape[1], 0.0, 1.0, support, coef, index, n_terms, intercept,
            gamma, out, r, svr,
        )  # fmt: skip
    return out


# ---------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class PredictorSpec:
    """Settings of a sensor's input predictor (Eqs. 5-6), validated on construction.

    Attributes:
        kind: ``"svr"`` (the paper's), ``"linear"`` or ``"last"``.
        window: Feature window ``L``: the number of past inputs a prediction uses.
        history: ``H``, the number of most recent inputs the predictor is refit on at the
            start of every action; must exceed ``window``.
        c: SVR regularisation ``C``.
        epsilon: SVR tube width, in the predictor's units.
        gamma: SVR RBF coefficient, or ``"scale"``.
        ridge: L2 penalty of the linear predictor.
        fit_on: :data:`FIT_ON`: the last ``H`` inputs, refit at every action's start
            (``"history"``), or the current action's inputs before each input
            (``"action"``: no prediction for an action's first ``L + 1`` inputs; at most
            the action's last ``H`` inputs; no fit outlives its action, so freezing a
            generator does not change it).
        units: ``"range"``: the predictor sees ``(x - min) / (max - min)``, so its
            constants do not depend on the sensor's units; ``"raw"``: the sensor's own
            values, so ``epsilon`` is in sensor units (scikit-learn's defaults as they are).
            The SVR's kernel in libsvm's form ``|a|^2 + |b|^2 - 2 a.b`` loses the
            distances of raw readings that are large against their spread (near 1e9,
            varying by 1): such a sensor wants ``"range"``.
    """

    kind: PredictorKind = "svr"
    window: int = 5
    history: int = 100
    c: float = 1.0
    epsilon: float = 0.1
    gamma: float | str = "scale"
    ridge: float = 1e-3
    units: Units = "range"
    fit_on: str = "history"

    def __post_init__(self) -> None:
        owner = "PredictorSpec"
        check_choice(owner, "kind", self.kind, PREDICTORS)
        check_integer(owner, "window", self.window, ge=1, le=1000, why="features per sample")
        check_integer(
            owner, "history", self.history, ge=1, le=MAX_HISTORY,
            why="the SVR's matrix is 2H x 2H float32, 64 MB at 2000",
        )  # fmt: skip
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
        check_choice(owner, "units", self.units, UNITS)
        check_choice(owner, "fit_on", self.fit_on, FIT_ON)

    @property
    def gamma_code(self) -> float:
        """``gamma`` as the kernels take it (:data:`~sgreward.core._svr_estimator.SCALE`: scale)."""
        return SCALE if self.gamma == "scale" else float(self.gamma)
