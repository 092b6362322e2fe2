"""The training loop of an SGR design, compiled: env, SGR and Q-learning in one numba loop.

Through :class:`~sgreward.envs.PathGridEnv`, :class:`~sgreward.gym.reward.SGRReward` and
:class:`~sgreward.agents.QLearningAgent` an action costs several Python calls, 4-6 times
the action itself (``make bench``), and an SGR design that never settles on the path takes
~200,000 actions per seed. :func:`train_sgr_compiled`
runs the same loop in compiled code: the same grid transitions, the same draws from the
same generators in the same order (numba shares NumPy's bit generators and reproduces
``uniform``, ``random`` and ``integers``; ``rng.choice(best)`` is
``best[rng.integers(0, len(best))]``), the same per-sensor kernels of the fast engine
(:mod:`sgreward.core.sensor`), the same SVR solver (:mod:`sgreward.core.svr`) and the same
integration kernels. Its actions, returns, Q-table and final SGR state are bit-identical
to the Python loop's (``tests/test_compiled.py`` compares them), so it is an
implementation detail of the fast engine, used whenever the design's config allows it
(:func:`supports_compiled`).
"""

from __future__ import annotations

from typing import Any, NamedTuple, TypeGuard

import numpy as np
from numpy.typing import NDArray

from sgreward._jit import jit
from sgreward.agents.qlearning import QLearningAgent
from sgreward.core.generator import RewardGenerator
from sgreward.core.integration import (
    LogarithmicIntegration,
    WeightedAverageIntegration,
    log_integration_row,
    weighted_average_row,
)
from sgreward.core.predictors import rbf_predict_stream
from sgreward.core.sensor import TRACE_FIELDS, sensor_pass
from sgreward.core.svr_fit import SCALE, fit_rbf_svr_stream
from sgreward.envs.maps import MOVES, GridMap
from sgreward.envs.path_grid import (
    SENSOR_NAMES,
    TEMPERATURE_HOT,
    TEMPERATURE_NORMAL,
    VIBRATION_NOISE,
    VIBRATION_PAVED,
    VIBRATION_UNEVEN,
    PathGridEnv,
)

__all__ = ["TRIALS_PER_CALL", "supports_compiled", "train_sgr_compiled"]

#: Trials per call of the compiled loop (the latency of Ctrl-C and SIGTERM in a run).
TRIALS_PER_CALL = 10


def supports_compiled(generator: object) -> TypeGuard[RewardGenerator]:
    """Whether :func:`train_sgr_compiled` can stand in for the Python loop.

    True for the fast engine's :class:`RewardGenerator` whose sensors are the env's three,
    in the env's order, each with an SVR predictor, and whose integration is one of the two
    paper methods.
    """
    if not isinstance(generator, RewardGenerator):
        return False
    if generator.sensor_names != SENSOR_NAMES:
        return False
    if not isinstance(generator.integration, LogarithmicIntegration | WeightedAverageIntegration):
        return False
    return all(s.spec.predictor.kind == "svr" for s in generator.sensors)


class _FitCache(NamedTuple):
    """Recent SVR fits per sensor, keyed by the raw history they were fitted on.

    Shapes: ``hist (n_sensors, K, H)``, ``length (n_sensors, K)`` (0: empty slot),
    ``sv (n_sensors, K, H, L)``, ``coef (n_sensors, K, H)``, ``n_sv (n_sensors, K)``,
    ``scalars (n_sensors, K, 2)`` (intercept, gamma), ``next (n_sensors,)`` (slot to
    overwrite, round robin).
    """

    hist: NDArray[np.float64]
    length: NDArray[np.int64]
    sv: NDArray[np.float64]
    coef: NDArray[np.float64]
    n_sv: NDArray[np.int64]
    scalars: NDArray[np.float64]
    next: NDArray[np.int64]


def _fit_cache(n_sensors: int, slots: int, history: int, window: int) -> _FitCache:
    return _FitCache(
        np.zeros((n_sensors, slots, history)),
        np.zeros((n_sensors, slots), dtype=np.int64),
        np.zeros((n_sensors, slots, history, window)),
        np.zeros((n_sensors, slots, history)),
        np.zeros((n_sensors, slots), dtype=np.int64),
        np.zeros((n_sensors, slots, 2)),
        np.zeros(n_sensors, dtype=np.int64),
    )


@jit
def _cached(hist: NDArray[np.float64], length: NDArray[np.int64], h: NDArray[np.float64]) -> int:
    """The slot whose history equals ``h``, or -1."""
    for slot in range(length.shape[0]):
        if length[slot] != h.shape[0]:
            continue
        same = True
        for k in range(h.shape[0]):
            if hist[slot, k] != h[k]:
                same = False
                break
        if same:
            return slot
    return -1


class _Buffers(NamedTuple):
    """Work arrays reused by every action.

    Shapes: ``block (n_sensors, n_in)`` (one row per sensor), ``prediction (n_in,)``,
    ``stream (L + n_in - 1,)``, ``scaled (H,)``.
    """

    block: NDArray[np.float64]
    prediction: NDArray[np.float64]
    stream: NDArray[np.float64]
    scaled: NDArray[np.float64]


class _SGR(NamedTuple):
    """A :class:`RewardGenerator` in arrays, for compiled code.

    Constants: ``par[i]`` is sensor ``i``'s ``(min, span, max, N, beta, S, k, gamma_t, C,
    epsilon, gamma)`` (``gamma`` is :data:`sgreward.core.svr.SCALE` for ``"scale"``), ``ipar[i]``
    its ``(L, H)``; ``kind`` 0 (logarithmic, ``ipars = (rho, 0, 0, 0)``) or 1 (weighted
    average, ``ipars = (x1, x2, x3, x4)``); ``gamma_e``. Learned state: ``hist (n_sensors,
    H)`` with ``hist_len``, ``delta``, ``d``. The last action's ``m_e`` and ``active``; an
    empty ``trace``; the fit cache and the work arrays.
    """

    par: NDArray[np.float64]
    ipar: NDArray[np.int64]
    kind: int
    ipars: NDArray[np.float64]
    gamma_e: float
    hist: NDArray[np.float64]
    hist_len: NDArray[np.int64]
    delta: NDArray[np.float64]
    d: NDArray[np.float64]
    m_e: NDArray[np.float64]
    active: NDArray[np.bool_]
    trace: NDArray[np.float64]
    cache: _FitCache
    buf: _Buffers


@jit
def _sgr_reward(sgr: _SGR) -> float:
    """One action of :meth:`RewardGenerator.evaluate_action` (Eqs. 1-17) on ``sgr.buf.block``.

    The block holds one row per sensor; the learned state in ``sgr`` is updated in place.
    """
    buf, cache, par, ipar = sgr.buf, sgr.cache, sgr.par, sgr.ipar
    hist, hist_len, delta, d = sgr.hist, sgr.hist_len, sgr.delta, sgr.d
    m_e, active = sgr.m_e, sgr.active
    n_in = buf.block.shape[1]
    prediction = buf.prediction
    for i in range(buf.block.shape[0]):
        lo, span, vmax = par[i, 0], par[i, 1], par[i, 2]
        window, history = ipar[i, 0], ipar[i, 1]
        n_hist = hist_len[i]
        h = hist[i, :n_hist]
        x = buf.block[i]
        prediction[:] = np.nan
        if n_hist > window:  # begin_action: refit on the last H inputs
            slot = _cached(cache.hist[i], cache.length[i], h)
            if slot < 0:  # a fit is deterministic: reuse one on the same history
                slot = cache.next[i]
                cache.next[i] = (slot + 1) % cache.length.shape[1]
                scaled = buf.scaled[:n_hist]
                for t in range(n_hist):
                    scaled[t] = (h[t] - lo) / span
                sv, coef, b, g = fit_rbf_svr_stream(
                    scaled, window, par[i, 8], par[i, 9], par[i, 10]
                )
                cache.hist[i, slot, :n_hist] = h
                cache.length[i, slot] = n_hist
                cache.n_sv[i, slot] = coef.shape[0]
                cache.sv[i, slot, : coef.shape[0], :window] = sv
                cache.coef[i, slot, : coef.shape[0]] = coef
                cache.scalars[i, slot, 0] = b
                cache.scalars[i, slot, 1] = g
            n_sv = cache.n_sv[i, slot]
            stream = buf.stream[: window + n_in - 1]
            stream[:window] = h[n_hist - window :]
            stream[window:] = x[:-1]
            rbf_predict_stream(
                stream, window, lo, span, cache.sv[i, slot, :n_sv, :window],
                cache.coef[i, slot, :n_sv], cache.scalars[i, slot, 0], cache.scalars[i, slot, 1],
                prediction, 0,
            )  # fmt: skip
        _, _, m, new_delta, new_d, act = sensor_pass(
            x, prediction, 0.0, 0, 0.5, delta[i], d[i], vmax, par[i, 3], par[i, 4],
            par[i, 5], par[i, 6], par[i, 7], sgr.gamma_e, sgr.trace,
        )  # fmt: skip
        m_e[i] = m
        active[i] = act
        delta[i] = new_delta
        d[i] = new_d
        # commit: the history becomes the last H inputs of (history, block)
        keep = min(history, n_hist + n_in)
        old = keep - n_in  # inputs kept from the old history (may be <= 0)
        if old > 0:
            hist[i, :old] = hist[i, n_hist - old : n_hist].copy()
            hist[i, old:keep] = x
        else:
            hist[i, :keep] = x[n_in - keep :]
        hist_len[i] = keep
    w = sgr.ipars
    if sgr.kind == 0:
        return log_integration_row(m_e, active, w[0])
    return weighted_average_row(m_e, active, w[0], w[1], w[2], w[3])


@jit
def _train(
    next_state: NDArray[np.int64],
    collide: NDArray[np.bool_],
    vib: NDArray[np.float64],
    temp: NDArray[np.float64],
    start: int,
    goal: int,
    q: NDArray[np.float64],
    epsilons: NDArray[np.float64],
    alpha: float,
    gamma: float,
    max_steps: int,
    step_reward: float,
    goal_reward: float,
    n_in: int,
    env_rng: Any,
    agent_rng: Any,
    sgr: _SGR,
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The loop of ``run_one`` for an SGR design; ``q`` and the SGR state change in place."""
    trials = epsilons.shape[0]
    n_actions = q.shape[1]
    actions = np.zeros(trials, dtype=np.int64)
    returns = np.zeros(trials)
    block = sgr.buf.block
    half = n_in // 2
    for trial in range(trials):
        eps = epsilons[trial]
        state = start
        total = 0.0
        steps = 0
        while True:
            if agent_rng.random() < eps:  # QLearningAgent.act
                action = agent_rng.integers(0, n_actions)
            else:
                row = q[state]
                best_value = row.max()
                n_best = 0
                for b in range(n_actions):
                    if row[b] == best_value:
                        n_best += 1
                pick = 0 if n_best == 1 else agent_rng.integers(0, n_best)
                action = -1
                for b in range(n_actions):
                    if row[b] == best_value:
                        if pick == 0:
                            action = b
                            break
                        pick -= 1
            nxt = next_state[state, action]  # PathGridEnv.step
            noise = env_rng.uniform(-1.0, 1.0, n_in)
            for j in range(n_in):
                here = state if j < half else nxt
                block[0, j] = vib[here] + VIBRATION_NOISE * noise[j]
                block[1, j] = temp[here]
                block[2, j] = 1.0 if (j >= half and collide[state, action]) else 0.0
            steps += 1
            terminated = nxt == goal
            r_env = step_reward + (goal_reward if terminated else 0.0)
            truncated = not terminated and steps >= max_steps
            reward = r_env + _sgr_reward(sgr)  # SGRReward, mode "add"
            target = reward if terminated else reward + gamma * q[nxt].max()  # Eq. 18
            q[state, action] += alpha * (target - q[state, action])
            total += reward
            state = nxt
            if terminated or truncated:
                break
        actions[trial] = steps
        returns[trial] = total
    return actions, returns


def _sgr_state(generator: RewardGenerator, n_in: int) -> _SGR:
    """``generator`` in arrays (constants and learned state), for ``n_in`` inputs per action."""
    n = generator.n_sensors
    par = np.empty((n, 11))
    ipar = np.empty((n, 2), dtype=np.int64)
    width = max(s.spec.predictor.history for s in generator.sensors)
    hist = np.zeros((n, width))
    hist_len = np.zeros(n, dtype=np.int64)
    for i, sensor in enumerate(generator.sensors):
        spec, p = sensor.spec, sensor.spec.predictor
        gamma = SCALE if p.gamma == "scale" else float(p.gamma)
        par[i, :7] = (spec.min, spec.span, spec.max, spec.n, spec.beta, spec.s, spec.k)
        par[i, 7:] = (spec.gamma_t, p.c, p.epsilon, gamma)
        ipar[i] = (p.window, p.history)
        hist_len[i] = sensor.history.shape[0]
        hist[i, : hist_len[i]] = sensor.history
    integ = generator.integration
    if isinstance(integ, LogarithmicIntegration):
        kind, ipars = 0, np.array([integ.rho, 0.0, 0.0, 0.0])
    elif isinstance(integ, WeightedAverageIntegration):
        kind, ipars = 1, np.array([integ.x1, integ.x2, integ.x3, integ.x4])
    else:  # supports_compiled rules this out
        raise TypeError(f"no compiled loop for integration {integ!r}")
    window = int(ipar[:, 0].max())
    return _SGR(
        par,
        ipar,
        kind,
        ipars,
        float(generator.gamma_e),
        hist,
        hist_len,
        np.array([s.delta for s in generator.sensors]),
        np.array([s.d for s in generator.sensors]),
        np.empty(n),
        np.empty(n, dtype=np.bool_),
        np.empty((len(TRACE_FIELDS), 0)),
        _fit_cache(n, 8, width, window),
        _Buffers(np.zeros((n, n_in)), np.zeros(n_in), np.zeros(window + n_in - 1), np.zeros(width)),
    )


def _grid_arrays(
    grid: GridMap,
) -> tuple[NDArray[np.int64], NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
    """Transitions and terrain levels per state index ``row * n_cols + col``."""
    n_states = grid.n_rows * grid.n_cols
    next_state = np.zeros((n_states, len(MOVES)), dtype=np.int64)
    collide = np.zeros((n_states, len(MOVES)), dtype=np.bool_)
    vib = np.zeros(n_states)
    temp = np.zeros(n_states)
    for pos in grid.free_squares():
        s = pos[0] * grid.n_cols + pos[1]
        vib[s] = VIBRATION_UNEVEN if grid.uneven(pos) else VIBRATION_PAVED
        temp[s] = TEMPERATURE_HOT if grid.hot(pos) else TEMPERATURE_NORMAL
        for a in range(len(MOVES)):
            dst, hit = grid.transition(pos, a)
            next_state[s, a] = dst[0] * grid.n_cols + dst[1]
            collide[s, a] = hit
    return next_state, collide, vib, temp


def train_sgr_compiled(
    env: PathGridEnv,
    generator: RewardGenerator,
    agent: QLearningAgent,
    epsilons: NDArray[np.float64],
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Train ``agent`` on ``env`` with SGR rewards ``r_EX + M*`` for ``len(epsilons)`` trials.

    The env must have been reset with its seed; ``env.np_random``, ``agent.rng``,
    ``agent.q`` and the generator's sensor states advance exactly as the Python loop of
    ``run_one`` would advance them.

    Args:
        env: The unwrapped PathGrid env (its grid, limits, rewards and noise generator).
        generator: The design's fast-engine generator (see :func:`supports_compiled`).
        agent: The Q-learning agent (table, rates, exploration generator).
        epsilons: Exploration rate per trial, shape ``(trials,)``.

    Returns:
        Actions and summed rewards per trial, shapes ``(trials,)``.
    """
    grid = env.grid
    next_state, collide, vib, temp = _grid_arrays(grid)
    sgr = _sgr_state(generator, env.inputs_per_action)
    eps = np.ascontiguousarray(epsilons, dtype=np.float64)
    parts = []
    # A few trials per compiled call: Ctrl-C and SIGTERM are handled between calls, so a
    # run stops within one chunk's time (compiled code cannot be interrupted).
    for first in range(0, eps.shape[0], TRIALS_PER_CALL):
        parts.append(
            _train(
                next_state,
                collide,
                vib,
                temp,
                grid.start[0] * grid.n_cols + grid.start[1],
                grid.goal[0] * grid.n_cols + grid.goal[1],
                agent.q,
                eps[first : first + TRIALS_PER_CALL],
                agent.alpha,
                agent.gamma,
                env.max_steps,
                env.step_reward,
                env.goal_reward,
                env.inputs_per_action,
                env.np_random,
                agent.rng,
                sgr,
            )
        )
    actions = np.concatenate([p[0] for p in parts]) if parts else np.zeros(0, dtype=np.int64)
    returns = np.concatenate([p[1] for p in parts]) if parts else np.zeros(0)
    for i, sensor in enumerate(generator.sensors):
        sensor.delta = float(sgr.delta[i])
        sensor.d = float(sgr.d[i])
        sensor.history = sgr.hist[i, : sgr.hist_len[i]].copy()
    return actions, returns
