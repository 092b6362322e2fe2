"""Runs of the path-learning experiment: one reward design and seed, or all of them.

:func:`run_one` is one run (a design, a seed, 1000 trials); :func:`run_experiment` runs every
(design, seed) of the settings, in worker processes (the package's one pool,
:mod:`sgreward._pool`: joblib's loky, as the sweeps), with a progress bar.

The four designs all wrap :class:`~sgreward.envs.PathGridEnv`: Manual1 and Manual2 with
:class:`~sgreward.manual.ManualReward`, PrevSGR and PropSGR with
:class:`~sgreward.gym.reward.SGRReward` around a :class:`~sgreward.RewardGenerator` using the
weighted average (Eq. 30) or the logarithmic integration (Eq. 31). The SGR state persists
across trials, as a robot's would.

After learning, the greedy path is read off the Q-table, and the branch actions of
Tables 4-7 are probed from copies of the design's final state (so measuring never changes
learning): each probe starts from a fresh copy, runs the action that leads to the branch
point on the ideal path (so the predictor has the context it has on the path), then
evaluates the branch action with fresh sensor noise.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sgreward._pool import map_unordered
from sgreward._progress import Progress, RunClock
from sgreward.agents.qlearning import QLearningAgent, epsilon_schedule
from sgreward.config import SGRConfig
from sgreward.engines import make_generator
from sgreward.envs.maps import (
    ACTION_NAMES,
    GridMap,
    Position,
    square_name,
)
from sgreward.envs.path_grid import PathGridEnv
from sgreward.errors import ConfigError
from sgreward.experiment.compiled import supports_compiled, train_sgr_compiled
from sgreward.experiment.probes import (
    LABEL_READINGS,
    BranchProbe,
    BranchRecorder,
    probe_final_state,
    probe_key,
)
from sgreward.experiment.settings import ExperimentSettings, Interpretation
from sgreward.gym.reward import SGRReward
from sgreward.manual import ManualReward

__all__ = [
    "ExperimentResult",
    "RunResult",
    "default_jobs",
    "greedy_path",
    "make_env",
    "run_experiment",
    "run_one",
]


@dataclass(frozen=True)
class RunResult:
    """What one (method, seed) run measured.

    Attributes:
        method: The reward design.
        seed: The seed.
        actions: Actions per trial, shape ``(trials,)`` (Fig. 3).
        returns: Sum of the design's rewards per trial, shape ``(trials,)``.
        greedy_path: Squares of the greedy path after learning (Fig. 4), e.g. ``"4a"``.
        reached_goal: Whether the greedy path reaches the goal.
        ideal: Whether the greedy path is the map's ideal path.
        probes: Branch measurements by label (Tables 4-7), for every label reading and
            timing: ``probes[probe_key(reading, timing)][label]``.
        sensor_names: Column names of the probe evaluations.
    """

    method: str
    seed: int
    actions: NDArray[np.int64]
    returns: NDArray[np.float64]
    greedy_path: list[str]
    reached_goal: bool
    ideal: bool
    probes: dict[str, dict[str, BranchProbe]]
    sensor_names: tuple[str, ...]

    def branch_probes(self, readings: Interpretation) -> dict[str, BranchProbe]:
        """The measurements under the settings' label reading and timing."""
        return self.probes[probe_key(readings.label, readings.probe)]


def make_env(
    method: str,
    grid: GridMap,
    config: SGRConfig,
    max_steps: int,
    seed: int,
    engine: str = "fast",
    collision: str = "second_half",
) -> Any:
    """The PathGrid env wrapped with the reward design ``method``."""
    env = PathGridEnv(grid, max_steps=max_steps, collision_duration=collision)
    if method == "Manual1":
        return ManualReward(env, "constant", seed=seed)
    if method == "Manual2":
        return ManualReward(env, "linear", seed=seed)
    integration = {"PrevSGR": "weighted_average", "PropSGR": "logarithmic"}.get(method)
    if integration is None:
        raise ConfigError(f"unknown method {method!r}", field="methods")
    return SGRReward(env, make_generator(config, integration, engine), mode="add")


def greedy_path(
    agent: QLearningAgent, grid: GridMap, max_steps: int
) -> tuple[list[Position], bool]:
    """The greedy path from the start (Fig. 4) and whether it reaches the goal.

    Follows the greedy policy (ties: lowest action) and stops at the goal, after
    ``max_steps`` moves, or when a square repeats.
    """
    policy = agent.greedy_policy()
    pos = grid.start
    path = [pos]
    seen = {pos}
    for _ in range(max_steps):
        nxt, _ = grid.transition(pos, int(policy[pos[0] * grid.n_cols + pos[1]]))
        path.append(nxt)
        if nxt == grid.goal:
            return path, True
        if nxt in seen:
            return path, False
        seen.add(nxt)
        pos = nxt
    return path, False


def _train_python(
    wrapped: Any,
    obs: Any,
    agent: QLearningAgent,
    settings: ExperimentSettings,
    n_cols: int,
    recorder: BranchRecorder,
    on_trials: Callable[[int], None] | None = None,
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Q-learning over ``settings.trials`` trials, one env step per action (any design).

    ``obs`` is the observation of the seeded reset that starts the first trial; the branch
    actions are recorded into ``recorder``; ``on_trials`` gets the finished trials' count.
    """
    actions = np.zeros(settings.trials, dtype=np.int64)
    returns = np.zeros(settings.trials)
    cut = settings.readings.truncation == "terminal"
    for trial in range(settings.trials):
        if trial:
            obs, _ = wrapped.reset()
        eps = epsilon_schedule(trial, settings.epsilon0, settings.epsilon_decay)
        state = int(obs[0]) * n_cols + int(obs[1])
        total = 0.0
        steps = 0
        while True:
            action = agent.act(state, eps)
            obs, reward, terminated, truncated, info = wrapped.step(action)
            nxt = int(obs[0]) * n_cols + int(obs[1])
            agent.update(state, action, float(reward), nxt, terminated or (truncated and cut))
            recorder.record(state, action, float(reward), info.get("sgr"))
            total += float(reward)
            steps += 1
            state = nxt
            if terminated or truncated:
                break
        actions[trial] = steps
        returns[trial] = total
        if on_trials is not None:
            on_trials(trial + 1)
    return actions, returns


def run_one(
    method: str,
    seed: int,
    settings: ExperimentSettings,
    config: SGRConfig,
    grid: GridMap,
    compiled: bool = True,
    progress: bool = False,
) -> RunResult:
    """Train one Q-learning agent with one reward design (Eqs. 18-19, Table 1) and measure.

    Randomness: ``SeedSequence(seed)`` is split into the env's noise, the agent's
    exploration, the design's own draws (Manual2) and the probes, the same for every design.

    Args:
        method: The reward design, one of :data:`~sgreward.experiment.METHODS`.
        seed: The seed.
        settings: Trials, limits, learning rates, probes, engine.
        config: The SGR config.
        grid: The map.
        compiled: Train SGR designs of the fast engine in the compiled loop of
            :mod:`sgreward.experiment.compiled` (bit-identical, 4-6x faster); False runs
            the Python loop through the Gymnasium wrappers.
        progress: A line on stderr every 10 s once the run has taken 10 s (trials done).
    """
    clock = RunClock(f"{method} seed {seed}", settings.trials) if progress else None
    env_ss, agent_ss, design_ss, probe_ss = np.random.SeedSequence(seed).spawn(4)
    design_seed = int(design_ss.generate_state(1)[0])
    collision = settings.readings.collision
    wrapped = make_env(
        method, grid, config, settings.max_steps, design_seed, settings.engine, collision
    )
    names = wrapped.generator.sensor_names if isinstance(wrapped, SGRReward) else ()
    recorder = BranchRecorder(grid, settings.branches, settings.probes, len(names))
    agent = QLearningAgent(
        grid.n_rows * grid.n_cols,
        len(ACTION_NAMES),
        np.random.default_rng(agent_ss),
        settings.alpha,
        settings.gamma,
        settings.q_init,
    )
    obs, _ = wrapped.reset(seed=int(env_ss.generate_state(1)[0]))
    if (
        compiled
        and isinstance(wrapped, SGRReward)
        and isinstance(wrapped.unwrapped, PathGridEnv)
        and supports_compiled(wrapped.generator)
    ):
        epsilons = np.array(
            [
                epsilon_schedule(t, settings.epsilon0, settings.epsilon_decay)
                for t in range(settings.trials)
            ]
        )
        actions, returns = train_sgr_compiled(
            wrapped.unwrapped,
            wrapped.generator,
            agent,
            epsilons,
            recorder,
            settings.readings.truncation == "terminal",
            clock,
        )
    else:
        actions, returns = _train_python(
            wrapped, obs, agent, settings, grid.n_cols, recorder, clock
        )
    path, reached = greedy_path(agent, grid, settings.max_steps)
    probe_rng = np.random.default_rng(probe_ss)
    probes = {}
    for reading in LABEL_READINGS:
        probes[probe_key(reading, "final_state")] = probe_final_state(
            wrapped, grid, settings.branches, settings.probes, reading, probe_rng
        )
        probes[probe_key(reading, "last_trials")] = recorder.probes(reading)
    return RunResult(
        method=method,
        seed=seed,
        actions=actions,
        returns=returns,
        greedy_path=[square_name(p) for p in path],
        reached_goal=reached,
        ideal=reached and path == grid.ideal_path(),
        probes=probes,
        sensor_names=names,
    )


@dataclass(frozen=True)
class ExperimentResult:
    """All runs of an experiment, ordered by method then seed (whatever ``jobs`` was)."""

    settings: ExperimentSettings
    config: SGRConfig
    grid: GridMap
    runs: tuple[RunResult, ...]

    def by_method(self, method: str) -> list[RunResult]:
        """The runs of one method, in seed order."""
        return [r for r in self.runs if r.method == method]


def default_jobs() -> int:
    """One worker per available core."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


#: One (method, seed) run of an experiment: settings, config, map and whether to show progress.
_Task = tuple[str, int, ExperimentSettings, SGRConfig, GridMap, bool]


def _task(args: _Task) -> RunResult:
    method, seed, settings, config, grid, progress = args
    return run_one(method, seed, settings, config, grid, progress=progress)


def run_experiment(
    settings: ExperimentSettings,
    config: SGRConfig,
    grid: GridMap,
    jobs: int = 1,
    progress: bool | None = None,
    on_result: Callable[[RunResult], None] | None = None,
) -> ExperimentResult:
    """Run every (method, seed) of ``settings``.

    Args:
        settings: Methods, seeds and learning settings.
        config: The SGR configuration of PrevSGR and PropSGR.
        grid: The map.
        jobs: Worker processes (1 runs in this process). Results do not depend on it;
            an exception or a signal stops every worker.
        progress: Show progress (None: a bar on a terminal, one line per run elsewhere).
        on_result: Called with each run as it finishes.

    Returns:
        The runs, ordered by method (as in ``settings.methods``) then seed.
    """
    show = progress is not False
    tasks = [(m, s, settings, config, grid, show) for m in settings.methods for s in settings.seeds]
    results: dict[tuple[str, int], RunResult] = {}
    if jobs > 1:
        _compile_once(settings, config)
    bar = Progress(len(tasks), "run", "runs (method x seed)", progress)
    try:  # workers are stopped whatever ends the loop (sgreward._pool)
        for run in map_unordered(_task, tasks if jobs <= 1 else _interleave(tasks), jobs):
            _collect(run, results, bar, on_result)
    finally:
        bar.close()
    ordered = tuple(results[(m, s)] for m, s, *_ in tasks)
    return ExperimentResult(settings, config, grid, ordered)


def _compile_once(settings: ExperimentSettings, config: SGRConfig) -> None:
    """Compile the generator's kernels here, before the workers start.

    On an empty numba cache every worker would otherwise compile the same kernels at once
    (issue 22's cold start); on a filled cache this only loads them. A few short actions
    of mid-range readings reach every kernel of an action, a predictor fit included.
    """
    if settings.engine != "fast" or not {"PrevSGR", "PropSGR"} & set(settings.methods):
        return
    generator = make_generator(config)
    low = np.array([s.min for s in config.sensors])
    span = np.array([s.max - s.min for s in config.sensors])
    block = low + span * np.linspace(0.49, 0.51, 20)[:, None]
    for _ in range(3):
        generator.evaluate_action(block)


def _collect(
    run: RunResult,
    results: dict[tuple[str, int], RunResult],
    bar: Progress,
    on_result: Callable[[RunResult], None] | None,
) -> None:
    results[(run.method, run.seed)] = run
    bar.update(f"{run.method} seed {run.seed}, {'ideal path' if run.ideal else 'not ideal'}")
    if on_result is not None:
        on_result(run)


def _interleave(
    tasks: Sequence[_Task],
) -> list[_Task]:
    """Start the slow SGR runs first so the pool does not end on a long tail."""
    return sorted(tasks, key=lambda t: t[0] not in ("PrevSGR", "PropSGR"))
