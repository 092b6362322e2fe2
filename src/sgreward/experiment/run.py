"""Run the experiment over methods and seeds, in parallel, with a progress bar."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from tqdm.auto import tqdm

from sgreward._parallel import map_unordered
from sgreward.config import SGRConfig
from sgreward.envs.maps import GridMap
from sgreward.experiment.runner import RunResult, run_one
from sgreward.experiment.settings import ExperimentSettings

__all__ = ["ExperimentResult", "default_jobs", "run_experiment"]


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


def _task(args: tuple[str, int, ExperimentSettings, SGRConfig, GridMap]) -> RunResult:
    return run_one(*args)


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
        progress: Show a progress bar (None: only on a terminal).
        on_result: Called with each run as it finishes.

    Returns:
        The runs, ordered by method (as in ``settings.methods``) then seed.
    """
    tasks = [(m, s, settings, config, grid) for m in settings.methods for s in settings.seeds]
    results: dict[tuple[str, int], RunResult] = {}
    bar = tqdm(
        total=len(tasks), desc="runs (method x seed)", unit="run", disable=_disable(progress)
    )
    try:
        if jobs <= 1:
            for task in tasks:
                _collect(_task(task), results, bar, on_result)
        else:  # workers are stopped whatever ends the loop (sgreward._parallel)
            for run in map_unordered(_task, _interleave(tasks), jobs):
                _collect(run, results, bar, on_result)
    finally:
        bar.close()
    ordered = tuple(results[(m, s)] for m, s, *_ in tasks)
    return ExperimentResult(settings, config, grid, ordered)


def _disable(progress: bool | None) -> bool | None:
    return None if progress is None else not progress


def _collect(
    run: RunResult,
    results: dict[tuple[str, int], RunResult],
    bar: tqdm,
    on_result: Callable[[RunResult], None] | None,
) -> None:
    results[(run.method, run.seed)] = run
    bar.set_postfix_str(f"{run.method} seed {run.seed}: {'ideal' if run.ideal else 'not ideal'}")
    bar.update(1)
    if on_result is not None:
        on_result(run)


def _interleave(
    tasks: Sequence[tuple[str, int, ExperimentSettings, SGRConfig, GridMap]],
) -> list[tuple[str, int, ExperimentSettings, SGRConfig, GridMap]]:
    """Start the slow SGR runs first so the pool does not end on a long tail."""
    return sorted(tasks, key=lambda t: t[0] not in ("PrevSGR", "PropSGR"))
