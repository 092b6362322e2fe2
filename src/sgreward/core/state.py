"""The generator's learned state in arrays, and the compiled generator step on it.

Everything a :class:`~sgreward.core.generator.RewardGenerator` learns lives in one
:class:`GeneratorState` of numpy arrays (thresholds, counters, histories, fitted
predictors, the current action's running sums), and the two kernels below are the only
code that changes it:

* :func:`begin_action`: refit every sensor's predictor on its last ``H`` inputs (Eqs. 5-6;
  a fit on a history seen before is reused, since fits are deterministic) and restart the
  action's running values (``M_E = 0.5``, Eq. 12);
* :func:`observe_block`: Eqs. 1-12 over a block of inputs, input by input
  (:func:`~sgreward.core.sensor.sensor_pass`), then append the block to the histories.

The batch and streaming APIs of the generator and the compiled experiment loop
(:mod:`sgreward.experiment.compiled`) all call these two, so they give the same numbers
bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from sgreward._jit import jit
from sgreward._types import BoolArray, FloatArray, IntArray
from sgreward.core.indicators import NEUTRAL_EVALUATION
from sgreward.core.linear_solver import extend_history, fit_from_sums, fit_work, refresh_history
from sgreward.core.predictors import (
    FIT_ON,
    KIND_CODES,
    KindSwitches,
    fit_predictor,
    kind_switches,
    predict_stream,
)
from sgreward.core.sensor import DIRECTIONS, TRACE_FIELDS, SensorSpec, sensor_pass

__all__ = [
    "CACHE_SLOTS",
    "DELTA_SCOPES",
    "DELTA_UPDATES",
    "GeneratorState",
    "begin_action",
    "begin_episode",
    "keeps_sums",
    "new_state",
    "observe_block",
    "scaled_history",
    "switches",
]

#: Fits kept per sensor for reuse (deterministic streams repeat their histories).
CACHE_SLOTS = 8

#: When Eq. 3 updates the threshold (a reading of the paper, docs/reproducing.md): at every
#: input, once per action (at the next action's start), or as ``n`` such steps then.
DELTA_UPDATES: tuple[str, ...] = ("input", "action", "action_inputs")
#: How long the threshold learns before it restarts from ``delta0``: the whole ``"run"``,
#: one ``"episode"`` (a trial of the paper, :func:`begin_episode`), or one ``"action"``.
DELTA_SCOPES: tuple[str, ...] = ("run", "episode", "action")

# Columns of GeneratorState.par and .ipar, and entries of .glob.
_LO, _SPAN, _MAX, _N, _BETA, _S, _K, _GAMMA_T, _C, _EPS, _GAMMA, _RIDGE, _LOW, _HIGH = range(14)
_DELTA0 = 14
_DIRECTION = 15  # Eq. 1's direction, an index of DIRECTIONS (beyond the paper)
_WINDOW, _HISTORY, _KIND, _FIT_ON = range(4)
_GAMMA_E, _FROZEN, _UPDATE, _SCOPE = range(4)
KIND_LAST = KIND_CODES["last"]
KIND_LINEAR = KIND_CODES["linear"]
_UPDATE_INPUT, _UPDATE_ACTION, _UPDATE_ACTION_INPUTS = range(3)
_SCOPE_RUN, _SCOPE_EPISODE, _SCOPE_ACTION = range(3)
_FIT_ON_ACTION = 1


class GeneratorState(NamedTuple):
    """A generator's constants and learned state, one row per sensor.

    Constants ``par``, ``ipar`` (by column: the ``_LO`` ... ``_FIT_ON`` indices above) and
    ``glob`` (``gamma_e``, frozen, the Eq. 3 reading); the learned state: the last ``H``
    inputs (``hist``, ``hist_len``), ``delta`` (Eq. 3), ``d`` (Eq. 8), the fit cache
    (``slot``, ``cache_*``), the current action (``total``, ``inputs``, ``m_e``, ``active``,
    Eqs. 2, 11, 12), the linear predictor's running sums (``lin``, ``lin_age``) and the
    work space ``scratch``. docs/architecture.md ("The generator's state") gives every
    field's shape and meaning.
    """

    par: FloatArray
    ipar: IntArray
    glob: FloatArray
    hist: FloatArray
    hist_len: IntArray
    delta: FloatArray
    d: FloatArray
    slot: IntArray
    cache_len: IntArray
    cache_hist: FloatArray
    cache_scaled: FloatArray
    cache_coef: FloatArray
    cache_index: IntArray
    cache_terms: IntArray
    cache_b: FloatArray
    cache_next: IntArray
    total: FloatArray
    inputs: IntArray
    m_e: FloatArray
    active: BoolArray
    lin: FloatArray
    lin_age: IntArray
    scratch: FloatArray


def new_state(
    specs: Sequence[SensorSpec],
    gamma_e: float,
    capacity: int = 128,
    delta_update: str = "input",
    delta_scope: str = "run",
) -> GeneratorState:
    """A fresh state for ``specs``: thresholds at ``delta0``, nothing seen, nothing fitted.

    Args:
        specs: The sensors, in column order.
        gamma_e: Eq. 12's discount rate.
        capacity: Inputs per call :func:`observe_block` can take before ``scratch`` must
            grow (:func:`with_capacity`).
        delta_update: When Eq. 3 runs, one of :data:`DELTA_UPDATES`.
        delta_scope: When the threshold restarts, one of :data:`DELTA_SCOPES`.
    """
    n = len(specs)
    width = max(s.predictor.history for s in specs)
    par = np.empty((n, 16))
    ipar = np.empty((n, 4), dtype=np.int64)
    for i, s in enumerate(specs):
        p = s.predictor
        lo, span = (s.min, s.span) if p.units == "range" else (0.0, 1.0)
        par[i, :_C] = (lo, span, s.max, s.n, s.beta, s.s, s.k, s.gamma_t)
        par[i, _C:_DIRECTION] = (p.c, p.epsilon, p.gamma_code, p.ridge, *s.clip_bounds, s.delta0)
        par[i, _DIRECTION] = DIRECTIONS.index(s.direction)
        ipar[i] = (p.window, p.history, KIND_CODES[p.kind], FIT_ON.index(p.fit_on))
    k = CACHE_SLOTS
    return GeneratorState(
        par=par,
        ipar=ipar,
        glob=np.array(
            [
                float(gamma_e),
                0.0,
                float(DELTA_UPDATES.index(delta_update)),
                float(DELTA_SCOPES.index(delta_scope)),
            ]
        ),
        hist=np.zeros((n, width)),
        hist_len=np.zeros(n, dtype=np.int64),
        delta=np.array([float(s.delta0) for s in specs]),
        d=np.zeros(n),
        slot=np.full(n, -1, dtype=np.int64),
        cache_len=np.zeros((n, k), dtype=np.int64),
        cache_hist=np.zeros((n, k, width)),
        cache_scaled=np.zeros((n, k, width)),
        cache_coef=np.zeros((n, k, width)),
        cache_index=np.zeros((n, k, width), dtype=np.int64),
        cache_terms=np.zeros((n, k), dtype=np.int64),
        cache_b=np.zeros((n, k, 2)),
        cache_next=np.zeros(n, dtype=np.int64),
        total=np.zeros(n),
        inputs=np.zeros(n, dtype=np.int64),
        m_e=np.full(n, NEUTRAL_EVALUATION),
        active=np.zeros(n, dtype=np.bool_),
        lin=np.zeros((n, int(ipar[:, 0].max()) + 3)),
        lin_age=np.zeros(n, dtype=np.int64),
        scratch=np.zeros((2, scratch_width(ipar, capacity))),
    )


def scratch_width(ipar: IntArray, n_inputs: int) -> int:
    """The width of ``scratch`` for blocks of ``n_inputs`` inputs.

    Room for the block and its windows (:func:`observe_block`), and for a fit's work space
    (:func:`begin_action`, :func:`~sgreward.core.linear_solver.fit_work`).
    """
    window, history = int(ipar[:, _WINDOW].max()), int(ipar[:, _HISTORY].max())
    return max(n_inputs + window, int(fit_work(history, window)))


def with_capacity(state: GeneratorState, n_inputs: int) -> GeneratorState:
    """``state``, with ``scratch`` grown if needed for blocks of ``n_inputs`` inputs."""
    need = scratch_width(state.ipar, n_inputs)
    if state.scratch.shape[1] >= need:
        return state
    return state._replace(scratch=np.zeros((2, max(need, 2 * state.scratch.shape[1]))))


def keeps_sums(state: GeneratorState) -> BoolArray:
    """Which sensors keep running sums (linear predictors fitted on the history), ``(n,)``."""
    kind, fit_on = state.ipar[:, _KIND], state.ipar[:, _FIT_ON]
    keeps: BoolArray = (kind == KIND_LINEAR) & (fit_on != _FIT_ON_ACTION)
    return keeps


def scaled_history(state: GeneratorState, i: int) -> FloatArray:
    """Sensor ``i``'s history as its predictor sees it, ``(x - lo) / span``, ``(hist_len,)``."""
    lo, span = float(state.par[i, _LO]), float(state.par[i, _SPAN])
    scaled: FloatArray = (state.hist[i, : state.hist_len[i]] - lo) / span
    return scaled


def switches(state: GeneratorState) -> KindSwitches:
    """The compile switches of the state's predictors (the kernels' last arguments)."""
    kind, fit_on = state.ipar[:, _KIND], state.ipar[:, _FIT_ON]
    own = bool(((kind != KIND_LAST) & (fit_on == _FIT_ON_ACTION)).any())
    return kind_switches(kind.tolist(), own)


def empty_trace(n_sensors: int) -> FloatArray:
    """The ``trace`` argument of :func:`observe_block` when no trace is wanted."""
    return np.empty((n_sensors, len(TRACE_FIELDS), 0))


@jit
def _find_fit(lengths: IntArray, histories: FloatArray, history: FloatArray) -> int:
    """The slot whose fit was made on ``history`` (``lengths (K,)``, ``histories (K, W)``)."""
    n = history.shape[0]
    for slot in range(lengths.shape[0]):
        if lengths[slot] != n:
            continue
        same = True
        for t in range(n):
            if histories[slot, t] != history[t]:
                same = False
                break
        if same:
            return slot
    return -1


# The helpers of the two kernels take numbers, not the state: numba passes a tuple of
# arrays by counting a reference to each of them, 0.2-0.3 us a call.
@jit(inline=True)
def _threshold_at_action_start(
    delta: float, total: float, n: int, vmax: float, beta: float, delta0: float, glob: FloatArray
) -> float:
    """Eq. 3 for the per-action readings (the last action's mean), then the action scope.

    Returns the threshold the action starts with.
    """
    update = glob[_UPDATE]
    if update != _UPDATE_INPUT and n > 0 and glob[_FROZEN] == 0.0:
        mu = min(total / n, vmax)  # never past max, as in sensor_pass
        rate = beta if update == _UPDATE_ACTION else 1.0 - (1.0 - beta) ** n
        delta = delta + rate * (mu - delta)
    if glob[_SCOPE] == _SCOPE_ACTION:
        delta = delta0
    return delta


@jit
def begin_episode(st: GeneratorState) -> None:
    """Start an episode (a trial): thresholds back to ``delta0`` if their scope is one.

    For the other scopes nothing changes. Call it outside an action.
    """
    if st.glob[_SCOPE] != _SCOPE_EPISODE:
        return
    for i in range(st.par.shape[0]):
        st.delta[i] = st.par[i, _DELTA0]
        st.total[i] = 0.0  # the last episode's action no longer updates the threshold
        st.inputs[i] = 0


@jit(inline=True)
def _tracks_sums(ipar: IntArray, i: int) -> bool:
    """Whether sensor ``i`` keeps running sums (a linear predictor fitted on the history)."""
    return bool(ipar[i, _KIND] == KIND_LINEAR and ipar[i, _FIT_ON] != _FIT_ON_ACTION)


@jit(inline=True)
def _incremental(ipar: IntArray, i: int, n: int) -> bool:
    """Whether sensor ``i``'s fit on ``n`` inputs is made from its running sums, ``O(L^3)``.

    Where ``L^2`` exceeds the pairs (short histories, long windows) the direct fit,
    ``O(n L)``, is as cheap, and is made instead.
    """
    window = ipar[i, _WINDOW]
    return _tracks_sums(ipar, i) and window * window <= n - window


@jit(inline=True)
def _refresh_sums(
    ipar: IntArray, par: FloatArray, i: int, hist: FloatArray, n: int, lin: FloatArray,
    lin_age: IntArray,
) -> None:  # fmt: skip
    """Recompute sensor ``i``'s running sums exactly, when due.

    Due once as many inputs as the history holds (or ``H``) came since the last time, so
    that rounding cannot build up.
    """
    if _tracks_sums(ipar, i) and (lin_age[i] >= n or lin_age[i] >= ipar[i, _HISTORY]):
        refresh_history(hist[i], n, par[i, _LO], par[i, _SPAN], ipar[i, _WINDOW], lin[i])
        lin_age[i] = 0


@jit
def begin_action(st: GeneratorState, svr: bool | None, linear: bool | None) -> None:
    """Start an action: refit the predictors on the last ``H`` inputs, ``M_E <- 0.5``.

    While the state is frozen (``glob[1]``) the predictors keep their fits. For the
    per-action readings of Eq. 3 the threshold learns the last action's mean first.
    ``svr`` and ``linear`` are the state's
    :data:`~sgreward.core.predictors.KindSwitches` (:func:`switches`).
    """
    for i in range(st.par.shape[0]):
        st.delta[i] = _threshold_at_action_start(
            st.delta[i], st.total[i], st.inputs[i], st.par[i, _MAX], st.par[i, _BETA],
            st.par[i, _DELTA0], st.glob,
        )  # fmt: skip
        _refresh_sums(st.ipar, st.par, i, st.hist, st.hist_len[i], st.lin, st.lin_age)
        st.total[i] = 0.0
        st.inputs[i] = 0
        st.m_e[i] = NEUTRAL_EVALUATION  # Eq. 12 starts every action at 0.5
        st.active[i] = False
        window, kind, n = st.ipar[i, _WINDOW], st.ipar[i, _KIND], st.hist_len[i]
        own = st.ipar[i, _FIT_ON] == _FIT_ON_ACTION  # fitted input by input (observe_block)
        if kind == KIND_LAST or own or n <= window or st.glob[1] != 0.0:  # no fit, or frozen
            continue
        # a fit from the running sums is made anew in slot 0; another reuses a fit on the
        # same history if the cache holds one (fits are deterministic)
        from_sums = _incremental(st.ipar, i, n) and linear is not None
        slot = 0 if from_sums else _find_fit(st.cache_len[i], st.cache_hist[i], st.hist[i, :n])
        if from_sums or slot < 0:
            if not from_sums:
                slot = st.cache_next[i]
                st.cache_next[i] = (slot + 1) % st.cache_len.shape[1]
            lo, span = st.par[i, _LO], st.par[i, _SPAN]
            scaled = st.cache_scaled[i, slot, :n]
            for t in range(n):
                st.cache_hist[i, slot, t] = st.hist[i, t]
                scaled[t] = (st.hist[i, t] - lo) / span
            st.cache_len[i, slot] = n
            # `linear is not None` written here: numba drops the linear fit from the
            # compiled code where linear is None only for a condition on it at the call
            if linear is not None and from_sums:
                need = fit_work(n, window)
                work = st.scratch[0, :need] if st.scratch.shape[1] >= need else np.empty(need)
                ridge, coef = st.par[i, _RIDGE], st.cache_coef[i, slot]
                b = fit_from_sums(scaled, window, ridge, st.lin[i], coef, work)
                g, terms = 0.0, window
            else:
                b, g, terms = fit_predictor(
                    kind, scaled, window, st.par[i, _C], st.par[i, _EPS], st.par[i, _GAMMA],
                    st.par[i, _RIDGE], st.cache_coef[i, slot], st.cache_index[i, slot], svr,
                    linear,
                )  # fmt: skip
            st.cache_terms[i, slot] = terms
            st.cache_b[i, slot, 0] = b
            st.cache_b[i, slot, 1] = g
        st.slot[i] = slot


@jit(inline=True)
def _input_beta(beta: float, glob: FloatArray) -> float:
    """Eq. 3's rate at each input: 0 while frozen or when Eq. 3 runs once per action."""
    if glob[_UPDATE] != _UPDATE_INPUT:
        return 0.0
    return float(beta * (1.0 - glob[_FROZEN]))


@jit
def _predict_from_the_action(
    st: GeneratorState,
    i: int,
    x: NDArray[np.float64],
    prediction: NDArray[np.float64],
    svr: bool | None,
    linear: bool | None,
) -> None:
    """Eq. 6 for each input of the block from a fit on the action's inputs before it.

    The reading ``fit_on = "action"``: input ``t_n`` of the action is predicted from
    ``t_{n-L} .. t_{n-1}`` by the predictor fitted on the (window, next) pairs of
    ``t_1 .. t_{n-1}`` (at most the last ``H``); with ``n - 1 <= L`` there is no pair and
    ``prediction[t]`` stays NaN. The action's inputs of earlier blocks are the last
    ``inputs[i]`` of the history.
    """
    window, history, kind, n = (
        st.ipar[i, _WINDOW],
        st.ipar[i, _HISTORY],
        st.ipar[i, _KIND],
        st.hist_len[i],
    )
    lo, span = st.par[i, _LO], st.par[i, _SPAN]
    before = min(st.inputs[i], n)
    own = np.empty(before + x.shape[0])  # the action's inputs so far, raw
    for t in range(before):
        own[t] = st.hist[i, n - before + t]
    for t in range(x.shape[0]):
        own[before + t] = x[t]
    scaled = np.empty(history)
    coef, index = np.empty(history), np.empty(history, dtype=np.int64)
    for t in range(x.shape[0]):
        m = before + t  # inputs of the action before x[t]
        if m <= window:
            continue
        first = max(0, m - history)
        for k in range(first, m):
            scaled[k - first] = (own[k] - lo) / span
        fit = scaled[: m - first]
        b, g, terms = fit_predictor(
            kind, fit, window, st.par[i, _C], st.par[i, _EPS], st.par[i, _GAMMA],
            st.par[i, _RIDGE], coef, index, svr, linear,
        )  # fmt: skip
        predict_stream(
            kind, own[m - window : m], window, lo, span, fit, coef, index, terms, b, g,
            prediction, t, svr,
        )  # fmt: skip


@jit
def observe_block(
    st: GeneratorState,
    rows: NDArray[np.float64],
    trace: FloatArray,
    svr: bool | None,
    linear: bool | None,
    own: bool | None,
) -> None:
    """Eqs. 1-12 over a block of inputs of the open action, and the histories extended.

    Args:
        st: The state (changed in place).
        rows: The inputs, one row per sensor: shape ``(n_sensors, n_inputs)``, finite
            (as :class:`sgreward.core.inputs.ReadingRules` makes them); ``n_inputs`` within
            ``scratch``'s capacity. Values beyond a sensor's ``clip_bounds`` are clipped in
            place.
        trace: Per-input traces, shape ``(n_sensors, 9, n_inputs)``, or
            ``(n_sensors, 9, 0)`` for none.
        svr: The state's SVR switch (:func:`switches`).
        linear: Its linear switch.
        own: Its switch of predictors fitted on the action's own inputs.
    """
    n_in = rows.shape[1]
    prediction = st.scratch[0, :n_in]
    for i in range(rows.shape[0]):
        x = rows[i]
        low, high = st.par[i, _LOW], st.par[i, _HIGH]
        for t in range(n_in):  # readings beyond the bounds saturate (as ReadingRules clips)
            x[t] = min(max(x[t], low), high)
        window, kind, n = st.ipar[i, _WINDOW], st.ipar[i, _KIND], st.hist_len[i]
        lo, span = st.par[i, _LO], st.par[i, _SPAN]
        prediction[:] = np.nan  # E_P = 1 where no prediction can be made
        slot = st.slot[i]
        fitted_on_action = False
        if own is not None:  # noqa: SIM102  (numba prunes this branch only when nested)
            if kind != KIND_LAST and st.ipar[i, _FIT_ON] == _FIT_ON_ACTION:
                _predict_from_the_action(st, i, x, prediction, svr, linear)
                fitted_on_action = True
        if not fitted_on_action and (kind == KIND_LAST or slot >= 0):
            past = min(n, window)
            first = window - past  # the first input with a full window before it
            if first < n_in:
                stream = st.scratch[1, : past + n_in - 1]
                for t in range(past):  # element by element: slice copies compile checks
                    stream[t] = st.hist[i, n - past + t]
                for t in range(n_in - 1):
                    stream[past + t] = x[t]
                terms = st.cache_terms[i, slot] if slot >= 0 else 0
                predict_stream(
                    kind, stream, window, lo, span, st.cache_scaled[i, slot],
                    st.cache_coef[i, slot], st.cache_index[i, slot], terms,
                    st.cache_b[i, slot, 0], st.cache_b[i, slot, 1], prediction, first, svr,
                )  # fmt: skip
        total, count, m_e, delta, d, active = sensor_pass(
            x, prediction, st.total[i], st.inputs[i], st.m_e[i], st.delta[i], st.d[i],
            st.par[i, _MAX], st.par[i, _N], _input_beta(st.par[i, _BETA], st.glob), st.par[i, _S],
            st.par[i, _K], st.par[i, _GAMMA_T], st.glob[0], trace[i], int(st.par[i, _DIRECTION]),
        )  # fmt: skip
        st.total[i], st.inputs[i], st.m_e[i] = total, count, m_e
        st.delta[i], st.d[i] = delta, d
        st.active[i] = st.active[i] or active
        if _tracks_sums(st.ipar, i):
            lo, span = st.par[i, _LO], st.par[i, _SPAN]
            hist_cap, w = st.ipar[i, _HISTORY], st.ipar[i, _WINDOW]
            extend_history(st.hist[i], n, hist_cap, lo, span, w, x, st.lin[i])
            st.lin_age[i] += n_in
        # the history becomes the last H inputs of (history, block)
        history = st.ipar[i, _HISTORY]
        keep = min(history, n + n_in)
        old = keep - n_in  # inputs kept from the old history (may be <= 0)
        if old > 0:
            for t in range(old):  # forwards: the source lies at or after the target
                st.hist[i, t] = st.hist[i, n - old + t]
            for t in range(n_in):
                st.hist[i, old + t] = x[t]
        else:
            for t in range(keep):
                st.hist[i, t] = x[n_in - keep + t]
        st.hist_len[i] = keep
