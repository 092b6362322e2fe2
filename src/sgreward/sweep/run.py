"""Run a sweep: one task per (cell, seed), on joblib's loky processes or a Dask cluster.

A task trains every design of its cell at one seed (:func:`run_task`, i.e.
:func:`~sgreward.experiment.runner.run_one` per design) and returns the runs. Cells that
differ only in how the results are read (``experiment.label``, ``experiment.probe``)
share their tasks: every run measures both readings.

Tasks are keyed by a hash of what they run (config, settings, map, seed, sgreward's
version and the compiled kernels' sources; not the rest of the Python code: after editing
the experiment itself, use a new folder), and each result is written under ``DIR/tasks/<key>.pkl``
atomically as soon as it arrives, so a sweep that was killed resumes with the missing
tasks only, and results never depend on the backend, the number of workers or the order
in which tasks finished. ``DIR/sweep.json`` ties the folder to the sweep file's digest: a
changed sweep file is refused unless ``allow_changed`` is set (then tasks whose key is
unchanged are reused). Task files are Python pickles: read only results folders you trust.

Backends: ``"loky"`` (joblib's process pool on this machine, ``jobs`` workers) and
``"dask"`` (joblib on ``dask.distributed``, optional extra ``sgreward[dask]``: a
``LocalCluster`` of ``jobs`` single-threaded workers, or the cluster at ``scheduler``).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import pickle
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from sgreward import __version__
from sgreward._io import remove_stale_temp_files, write_atomic
from sgreward._jit import SOURCES_HASH
from sgreward.config import dump_config
from sgreward.errors import ConfigError
from sgreward.experiment.runner import ExperimentResult, RunResult, default_jobs, run_one
from sgreward.experiment.settings import ExperimentSettings
from sgreward.sweep.spec import Cell, SweepSpec

__all__ = ["BACKENDS", "SweepResult", "Task", "run_sweep", "run_task"]

BACKENDS = ("loky", "dask")
#: Readings that only change how runs are read, not what is trained.
_ANALYSIS_READINGS = ("label", "probe")


@dataclass(frozen=True)
class Task:
    """One (cell, seed): every design of the cell trained at one seed.

    Attributes:
        key: Hash of what the task runs (its result file is ``tasks/<key>.pkl``).
        seed: The seed.
        settings: The cell's settings, restricted to this seed.
        config: The SGR config.
        grid: The map.
        cost: A rough relative cost, to start the slow tasks first.
    """

    key: str
    seed: int
    settings: ExperimentSettings
    config: Any
    grid: Any
    cost: float


@dataclass(frozen=True)
class SweepResult:
    """What a finished sweep measured: every cell's runs, seed by seed.

    Attributes:
        spec: The sweep.
        runs: ``runs[cell.index][seed]``: the cell's runs at that seed, in method order.
        ran: Tasks run by this call (the others were found in the results folder).
        total: Distinct tasks of the sweep.
    """

    spec: SweepSpec
    runs: dict[int, dict[int, tuple[RunResult, ...]]]
    ran: int
    total: int

    def experiment(self, cell: Cell, seeds: tuple[int, ...] | None = None) -> ExperimentResult:
        """The cell's runs as an :class:`ExperimentResult` (all seeds, or ``seeds``)."""
        import dataclasses

        chosen = cell.settings.seeds if seeds is None else seeds
        settings = dataclasses.replace(cell.settings, seeds=tuple(chosen))
        by_seed = self.runs[cell.index]
        runs = [r for s in chosen for r in by_seed[s]]
        runs.sort(key=lambda r: (settings.methods.index(r.method), chosen.index(r.seed)))
        return ExperimentResult(settings, cell.config, cell.grid, tuple(runs))


def _task_for(cell: Cell, seed: int) -> Task:
    import dataclasses

    readings = dataclasses.replace(cell.settings.readings, label="entered", probe="final_state")
    settings = dataclasses.replace(cell.settings, seeds=(seed,), readings=readings)
    identity = {
        "config": dump_config(cell.config),
        "settings": {k: v for k, v in settings.as_dict().items() if k != "seeds"},
        "map": cell.grid.render(),
        "seed": seed,
        "version": __version__,
        "kernels": SOURCES_HASH,
    }
    key = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:20]
    sgr = sum(m.endswith("SGR") for m in settings.methods)
    raw = any(s.predictor.units == "raw" and s.predictor.kind == "svr" for s in cell.config.sensors)
    cost = settings.trials * (len(settings.methods) + sgr * (20 if raw else 3))
    return Task(key, seed, settings, cell.config, cell.grid, float(cost))


def run_task(task: Task) -> tuple[str, tuple[RunResult, ...]]:
    """Train every design of a task at its seed (what a worker runs)."""
    runs = tuple(
        run_one(method, task.seed, task.settings, task.config, task.grid)
        for method in task.settings.methods
    )
    return task.key, runs


@contextlib.contextmanager
def _dask(scheduler: str | None, jobs: int) -> Iterator[None]:
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError(
            "--backend dask needs dask.distributed: pip install 'sgreward[dask]' "
            "(or use --backend loky)",
            field="backend",
        ) from None
    import joblib

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None
        )
    try:
        client = Client(cluster if cluster is not None else scheduler, timeout="30s")
    except OSError as exc:
        if cluster is not None:
            cluster.close()
        raise ConfigError(
            f"--scheduler {scheduler}: cannot connect: {exc}", field="scheduler"
        ) from None
    try:
        with joblib.parallel_config(backend="dask"):
            yield
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _execute(
    todo: list[Task], backend: str, jobs: int, scheduler: str | None
) -> Iterator[tuple[str, tuple[RunResult, ...]]]:
    from joblib import Parallel, delayed

    if backend == "loky":
        if jobs <= 1:
            yield from (run_task(t) for t in todo)
            return
        parallel = Parallel(n_jobs=jobs, backend="loky", return_as="generator_unordered")
        yield from parallel(delayed(run_task)(t) for t in todo)
        return
    with _dask(scheduler, jobs):
        parallel = Parallel(n_jobs=-1, return_as="generator_unordered")
        yield from parallel(delayed(run_task)(t) for t in todo)


def _manifest(spec: SweepSpec, tasks: dict[tuple[int, int], Task]) -> dict[str, Any]:
    return {
        "digest": spec.digest,
        "source": spec.source,
        "sgreward": __version__,
        "cells": [
            {
                "index": c.index,
                "label": c.label,
                "values": c.values,
                "tasks": {str(s): tasks[(c.index, s)].key for s in spec.seeds},
            }
            for c in spec.cells
        ],
    }


def _check_folder(out: Path, spec: SweepSpec, allow_changed: bool) -> None:
    path = out / "sweep.json"
    if not path.exists():
        return
    try:
        old = json.loads(path.read_text(encoding="utf-8")).get("digest")
    except (OSError, ValueError, AttributeError):
        old = None
    if old != spec.digest and not allow_changed:
        raise ConfigError(
            f"--out {out}: holds results of a different sweep (sweep.json digest {old!s:.12} "
            f"!= {spec.digest:.12}); use a new --out, or --allow-changed to reuse the tasks "
            "that did not change",
            field="out",
        )


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    backend: str = "loky",
    jobs: int | None = None,
    scheduler: str | None = None,
    allow_changed: bool = False,
    progress: bool | None = None,
) -> SweepResult:
    """Run every task of a sweep that ``out`` does not hold yet, and collect them all.

    Args:
        spec: The sweep (:func:`~sgreward.sweep.load_sweep`).
        out: The results folder (``tasks/`` and ``sweep.json`` live there).
        backend: ``"loky"`` or ``"dask"``.
        jobs: Workers (default: one per core); with ``scheduler``, ignored.
        scheduler: A Dask scheduler address (``tcp://HOST:PORT``); implies ``"dask"``.
        allow_changed: Reuse the unchanged tasks of a folder made by another sweep file.
        progress: Show a progress bar (None: only on a terminal).

    Returns:
        The runs of every cell and seed.

    Raises:
        ConfigError: On an unknown backend, a folder of another sweep, or a Dask
            backend without ``dask.distributed``.
    """
    if scheduler is not None:
        backend = "dask"
    if backend not in BACKENDS:
        raise ConfigError(f"backend must be one of {BACKENDS}, got {backend!r}", field="backend")
    workers = default_jobs() if jobs is None else max(1, int(jobs))
    out = Path(out)
    _check_folder(out, spec, allow_changed)
    folder = out / "tasks"
    folder.mkdir(parents=True, exist_ok=True)
    remove_stale_temp_files(folder)
    tasks = {(c.index, s): _task_for(c, s) for c in spec.cells for s in spec.seeds}
    write_atomic(out / "sweep.json", json.dumps(_manifest(spec, tasks), indent=1).encode())
    unique = {t.key: t for t in tasks.values()}
    todo = [t for k, t in unique.items() if not (folder / f"{k}.pkl").exists()]
    todo.sort(key=lambda t: -t.cost)  # slow first: the pool does not end on a long tail
    bar = tqdm(
        total=len(unique),
        initial=len(unique) - len(todo),
        desc="tasks (cell x seed)",
        unit="task",
        disable=None if progress is None else not progress,
    )
    try:
        for key, runs in _execute(todo, backend, workers, scheduler):
            write_atomic(folder / f"{key}.pkl", pickle.dumps(runs, protocol=5))
            bar.update(1)
    finally:
        bar.close()
    loaded = {key: _load_task(folder / f"{key}.pkl") for key in unique}
    by_cell = {
        c.index: {s: loaded[tasks[(c.index, s)].key] for s in spec.seeds} for c in spec.cells
    }
    return SweepResult(spec, by_cell, len(todo), len(unique))


def _load_task(path: Path) -> tuple[RunResult, ...]:
    try:
        with open(path, "rb") as fh:
            runs = pickle.load(fh)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError) as exc:
        raise ConfigError(
            f"{path}: unreadable task result ({type(exc).__name__}: {exc}); delete it and "
            "rerun to run that task again",
            file=str(path),
        ) from None
    if not isinstance(runs, tuple) or not all(isinstance(r, RunResult) for r in runs):
        raise ConfigError(f"{path}: not a task result; delete it and rerun", file=str(path))
    return runs
