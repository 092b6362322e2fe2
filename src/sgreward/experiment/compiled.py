"""The training loop of an SGR design, compiled: env, SGR and Q-learning in one numba loop.

Through :class:`~sgreward.envs.PathGridEnv`, :class:`~sgreward.gym.SGRReward` and
:class:`~sgreward.agents.QLearningAgent` an action costs several Python calls, 4-6 times
the action itself (``make bench``), and an SGR design that never settles on the path takes
~200,000 actions per seed. :func:`train_sgr_compiled` runs the same loop without Python in
between, and it is made of the same kernels, not copies of them: the grid's sensor model
(:func:`~sgreward.envs.path_grid.fill_sensor_rows`) on the env's own map arrays
(:func:`~sgreward.envs.path_grid.grid_arrays`), the generator step on the generator's
own state (:func:`~sgreward.core.state.begin_action`,
:func:`~sgreward.core.state.observe_block`), the integration
(:func:`~sgreward.core.integration.integrate_row`) and the agent
(:func:`~sgreward.agents.qlearning.epsilon_greedy`,
:func:`~sgreward.agents.qlearning.q_update`) and the branch record
(:func:`~sgreward.experiment._record.record_step`), drawing from the same NumPy generators in
the same order (numba shares NumPy's bit generators). So its actions, returns, Q-table and
final SGR state equal the Python loop's bit for bit (``tests/test_compiled.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple, TypeGuard

import numpy as np
from numpy.typing import NDArray

from sgreward._jit import jit
from sgreward.agents.qlearning import QLearningAgent, epsilon_greedy, q_update
from sgreward.core.generator import RewardGenerator
from sgreward.core.integration import integrate_row
from sgreward.core.state import (
    GeneratorState,
    begin_action,
    begin_episode,
    empty_trace,
    observe_block,
    switches,
)
from sgreward.envs.path_grid import SENSOR_NAMES, GridArrays, PathGridEnv, fill_sensor_rows
from sgreward.experiment._record import RecorderArrays, record_step
from sgreward.experiment.probes import BranchRecorder

__all__ = ["TRIALS_PER_CALL", "LoopSettings", "supports_compiled", "train_sgr_compiled"]

#: Trials per call of the compiled loop (the latency of Ctrl-C and SIGTERM in a run).
TRIALS_PER_CALL = 10


def supports_compiled(generator: object) -> TypeGuard[RewardGenerator]:
    """Whether :func:`train_sgr_compiled` can stand in for the Python loop.

    True for the fast engine's :class:`RewardGenerator` whose sensors are the env's three,
    in the env's order, and whose integration is one of the two paper methods.
    """
    if not isinstance(generator, RewardGenerator):
        return False
    if generator.sensor_names != SENSOR_NAMES:
        return False
    return callable(getattr(generator.integration, "kernel_params", None))


class LoopSettings(NamedTuple):
    """The scalars of the training loop (Table 1, the env's limits and rewards, readings).

    Attributes:
        start: State index of the start square.
        goal: State index of the goal square.
        alpha: Q-learning rate (Eq. 18).
        gamma: Q-learning discount (Eq. 18).
        max_steps: Actions after which a trial ends (Table 1).
        step_reward: ``r_step`` (Eq. 29).
        goal_reward: ``r_goal`` (Eq. 29).
        whole_collision: A collision reads 1 for the whole action, not the second half.
        terminal_truncation: The action limit ends a trial without bootstrapping.
        integration: The integration's kernel code (Eq. 14 or Eq. 16).
    """

    start: int
    goal: int
    alpha: float
    gamma: float
    max_steps: int
    step_reward: float
    goal_reward: float
    whole_collision: bool
    terminal_truncation: bool
    integration: int


@jit
def _train(
    grid: GridArrays,
    loop: LoopSettings,
    q: NDArray[np.float64],
    epsilons: NDArray[np.float64],
    env_rng: Any,
    agent_rng: Any,
    sgr: GeneratorState,
    params: NDArray[np.float64],
    rows: NDArray[np.float64],
    trace: NDArray[np.float64],
    rec: RecorderArrays,
    svr: bool | None,
    linear: bool | None,
    own: bool | None,
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The loop of ``run_one`` for an SGR design; ``q``, ``sgr`` and ``rec`` change in place.

    ``svr`` and ``linear`` are the generator state's compile switches
    (:func:`sgreward.core.state.switches`).
    """
    trials = epsilons.shape[0]
    actions = np.zeros(trials, dtype=np.int64)
    returns = np.zeros(trials)
    n_in = rows.shape[1]
    for trial in range(trials):
        state = loop.start
        total = 0.0
        steps = 0
        begin_episode(sgr)  # SGRReward.reset
        while True:
            action = epsilon_greedy(q[state], epsilons[trial], agent_rng)  # agent.act
            nxt = grid.next_state[state, action]  # PathGridEnv.step
            coll = 1.0 if grid.collide[state, action] else 0.0  # collision_levels
            noise = env_rng.uniform(-1.0, 1.0, n_in)
            fill_sensor_rows(
                (grid.vib[state], grid.vib[nxt]),
                (grid.temp[state], grid.temp[nxt]),
                (coll if loop.whole_collision else 0.0, coll),
                noise,
                rows,
            )
            steps += 1
            terminated = nxt == loop.goal
            truncated = not terminated and steps >= loop.max_steps
            begin_action(sgr, svr, linear)  # SGRReward: generator.evaluate_action, mode "add"
            observe_block(sgr, rows, trace, svr, linear, own)
            r_env = loop.step_reward + (loop.goal_reward if terminated else 0.0)
            reward = r_env + integrate_row(loop.integration, params, sgr.m_e, sgr.active)
            end = terminated or (truncated and loop.terminal_truncation)
            q_update(q, state, action, reward, nxt, end, loop.alpha, loop.gamma)
            record_step(rec, state, action, reward, sgr.m_e, sgr.active)  # BranchRecorder
            total += reward
            state = nxt
            if terminated or truncated:
                break
        actions[trial] = steps
        returns[trial] = total
    return actions, returns


def train_sgr_compiled(
    env: PathGridEnv,
    generator: RewardGenerator,
    agent: QLearningAgent,
    epsilons: NDArray[np.float64],
    recorder: BranchRecorder | None = None,
    terminal_truncation: bool = False,
    on_trials: Callable[[int], None] | None = None,
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Train ``agent`` on ``env`` with SGR rewards ``r_EX + M*`` for ``len(epsilons)`` trials.

    The env must have been reset with its seed; ``env.np_random``, ``agent.rng``,
    ``agent.q`` and the generator's state advance exactly as the Python loop of
    ``run_one`` would advance them.

    Args:
        env: The unwrapped PathGrid env (its grid, limits, rewards and noise generator).
        generator: The design's fast-engine generator (see :func:`supports_compiled`).
        agent: The Q-learning agent (table, rates, exploration generator).
        epsilons: Exploration rate per trial, shape ``(trials,)``.
        recorder: Records the branch actions of the run (as the Python loop does).
        terminal_truncation: Whether the action limit ends a trial without bootstrapping
            (:attr:`~sgreward.experiment.settings.Interpretation.truncation`).
        on_trials: Called with the number of finished trials after each compiled call
            (progress).

    Returns:
        Actions and summed rewards per trial, shapes ``(trials,)``.
    """
    grid = env.grid
    generator.prepare(env.inputs_per_action)
    kind, params = generator.integration.kernel_params()  # type: ignore[attr-defined]
    rows = np.empty((len(SENSOR_NAMES), env.inputs_per_action))
    trace = empty_trace(len(SENSOR_NAMES))
    eps = np.ascontiguousarray(epsilons, dtype=np.float64)
    if recorder is None:
        recorder = BranchRecorder(grid, (), 1, len(SENSOR_NAMES))
    loop = LoopSettings(
        start=grid.start[0] * grid.n_cols + grid.start[1],
        goal=grid.goal[0] * grid.n_cols + grid.goal[1],
        alpha=float(agent.alpha),
        gamma=float(agent.gamma),
        max_steps=int(env.max_steps),
        step_reward=float(env.step_reward),
        goal_reward=float(env.goal_reward),
        whole_collision=env.collision_duration == "whole",
        terminal_truncation=bool(terminal_truncation),
        integration=int(kind),
    )
    rec = recorder.arrays
    kinds = switches(generator.state)  # the compile switches: constant over the run
    parts = []
    # A few trials per compiled call: Ctrl-C and SIGTERM are handled between calls, so a
    # run stops within one chunk's time (compiled code cannot be interrupted).
    for first in range(0, eps.shape[0], TRIALS_PER_CALL):
        chunk = eps[first : first + TRIALS_PER_CALL]
        rngs = (env.np_random, agent.rng)
        state = generator.state
        args = (env.arrays, loop, agent.q, chunk, *rngs, state, params, rows, trace, rec)
        parts.append(_train(*args, *kinds))
        if on_trials is not None:
            on_trials(first + chunk.shape[0])
    actions = np.concatenate([p[0] for p in parts]) if parts else np.zeros(0, dtype=np.int64)
    returns = np.concatenate([p[1] for p in parts]) if parts else np.zeros(0)
    return actions, returns
