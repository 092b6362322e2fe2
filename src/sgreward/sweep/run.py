"""Run a sweep: one task per (cell, seed), on joblib's loky processes or a Dask cluster.

A task trains every design of its cell at one seed (:func:`run_task`, i.e.
:func:`~sgreward.experiment.runner.run_one` per design) and returns the runs. Cells that
differ only in how the results are read (``experiment.label``, ``experiment.probe``)
share their tasks: every run measures both readings.

Tasks are keyed by a hash of what they run (config, settings, map, seed, sgreward's
version, the compiled kernels' sources and numba's version, and every source file of the
package, :func:`~sgreward.sweep._taskfile.package_digest`: code edited anywhere runs every
task again), and each result is written under
``DIR/tasks/<key>.json`` atomically as soon as it arrives, so a sweep that was killed
resumes with the missing tasks only, and results never depend on the backend, the number
of workers or the order in which tasks finished. ``DIR/sweep.json`` ties the folder to the
sweep file's digest: a changed sweep file is refused unless ``allow_changed`` is set (then
tasks whose key is unchanged are reused).

Task files are plain JSON data, never code (:mod:`sgreward.sweep._taskfile`): every array
with its dtype and shape, and a SHA-256 digest of the canonical payload and the task key.
A file that fails any check (digest, key, schema, the task's methods, seed and trials, a
size bound, a regular file) is not trusted: its task runs again, and the count is printed
and kept in ``sweep.json``. The digest detects corruption and files not written for this
task; it is not a signature (whoever can write the folder can write its results).
Old pickle task files (``tasks/*.pkl``) are never opened.

Backends: ``"loky"`` (joblib's process pool on this machine, ``jobs`` workers) and
``"dask"`` (joblib on ``dask.distributed``, optional extra ``sgreward[dask]``: a
``LocalCluster`` of ``jobs`` single-threaded workers, or the cluster at ``scheduler``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sgreward._io import folder_lock, remove_stale_temp_files, write_atomic
from sgreward._jit import SOURCES_HASH
from sgreward._pool import map_unordered
from sgreward._progress import Progress
from sgreward._validation import check_choice
from sgreward._version import __version__
from sgreward.config import dump_config
from sgreward.errors import ConfigError
from sgreward.experiment.runner import ExperimentResult, RunResult, default_jobs, run_one
from sgreward.sweep._taskfile import (
    Task,
    TaskFileError,
    decode_task,
    encode_task,
    package_digest,
    read_task_file,
)
from sgreward.sweep.spec import Cell, SweepSpec

__all__ = ["BACKENDS", "SweepResult", "Task", "run_sweep", "run_task"]

BACKENDS = ("loky", "dask")
#: Seconds to wait for a Dask scheduler before giving up.
SCHEDULER_TIMEOUT = 10.0
_ADDRESS = re.compile(r"^(tcp|tls|ucx|ws|wss|inproc)://[^\s/]+$")
#: Readings that only change how runs are read, not what is trained.
_ANALYSIS_READINGS = ("label", "probe")


@dataclass(frozen=True)
class SweepResult:
    """What a finished sweep measured: every cell's runs, seed by seed.

    Attributes:
        spec: The sweep.
        runs: ``runs[cell.index][seed]``: the cell's runs at that seed, in method order.
        ran: Tasks run by this call (the others were found in the results folder).
        total: Distinct tasks of the sweep.
        rejected: Task files found but not trusted (failed a check), whose tasks ran again.
    """

    spec: SweepSpec
    runs: dict[int, dict[int, tuple[RunResult, ...]]]
    ran: int
    total: int
    rejected: int = 0

    def experiment(self, cell: Cell, seeds: tuple[int, ...] | None = None) -> ExperimentResult:
        """The cell's runs as an :class:`ExperimentResult` (all seeds, or ``seeds``)."""
        chosen = cell.settings.seeds if seeds is None else seeds
        settings = dataclasses.replace(cell.settings, seeds=tuple(chosen))
        by_seed = self.runs[cell.index]
        runs = [r for s in chosen for r in by_seed[s]]
        runs.sort(key=lambda r: (settings.methods.index(r.method), chosen.index(r.seed)))
        return ExperimentResult(settings, cell.config, cell.grid, tuple(runs))


def _task_for(cell: Cell, seed: int) -> Task:
    return _cell_tasks(cell, (seed,))[0]


def _cell_tasks(cell: Cell, seeds: tuple[int, ...]) -> list[Task]:
    """The cell's task at every seed (what is seed-independent is computed once)."""
    readings = dataclasses.replace(cell.settings.readings, label="entered", probe="final_state")
    base = dataclasses.replace(cell.settings, seeds=(seeds[0],), readings=readings)
    identity = {
        "config": dump_config(cell.config),
        "settings": {k: v for k, v in base.as_dict().items() if k != "seeds"},
        "map": cell.grid.render(),
        "seed": 0,
        "version": __version__,
        "kernels": SOURCES_HASH,
        "code": package_digest(),
    }
    sgr = sum(m.endswith("SGR") for m in base.methods)
    raw = any(s.predictor.units == "raw" and s.predictor.kind == "svr" for s in cell.config.sensors)
    cost = float(base.trials * (len(base.methods) + sgr * (20 if raw else 3)))
    tasks = []
    for seed in seeds:
        identity["seed"] = seed
        key = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:20]
        settings = dataclasses.replace(base, seeds=(seed,))
        tasks.append(Task(key, seed, settings, cell.config, cell.grid, cost))
    return tasks


def run_task(task: Task) -> tuple[str, tuple[RunResult, ...]]:
    """Train every design of a task at its seed (what a worker runs)."""
    runs = tuple(
        run_one(method, task.seed, task.settings, task.config, task.grid)
        for method in task.settings.methods
    )
    return task.key, runs


def check_scheduler(scheduler: str) -> None:
    """Refuse a scheduler address that is not ``PROTOCOL://HOST[:PORT]`` (one line).

    Raises:
        ConfigError: Naming ``--scheduler`` and the address.
    """
    if not isinstance(scheduler, str) or not _ADDRESS.match(scheduler.strip()):
        raise ConfigError(
            f"--scheduler {scheduler!r}: not a scheduler address; expected "
            "tcp://HOST:PORT (or tls://, ucx://, ws://, inproc://)",
            field="scheduler",
        )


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

    if scheduler is not None:
        check_scheduler(scheduler)
    cluster = None
    try:
        if scheduler is None:
            cluster = LocalCluster(
                n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None
            )
        client = Client(
            cluster if cluster is not None else scheduler.strip(),  # type: ignore[union-attr]
            timeout=f"{SCHEDULER_TIMEOUT}s",
        )
    except Exception as exc:  # distributed raises many kinds: each in one line
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close()
        what = f"--scheduler {scheduler}" if scheduler is not None else "--backend dask"
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise ConfigError(
            f"{what}: cannot connect within {SCHEDULER_TIMEOUT:g} s: {detail:.300}",
            field="scheduler",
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
    if backend == "loky":  # each worker exits when this process is gone (sgreward._pool)
        yield from map_unordered(run_task, todo, jobs)
        return
    with _dask(scheduler, jobs):
        yield from map_unordered(run_task, todo, jobs, backend="joblib")


def _manifest(
    spec: SweepSpec, tasks: dict[tuple[int, int], Task], rejected: list[str]
) -> dict[str, Any]:
    return {
        "digest": spec.digest,
        "source": spec.source,
        "sgreward": __version__,
        "task_format": "json+sha256",
        "rejected_task_files": len(rejected),
        "rejected_examples": rejected[:20],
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
        progress: Show progress (None: a bar on a terminal, one line per task elsewhere).

    Returns:
        The runs of every cell and seed.

    Raises:
        ConfigError: On an unknown backend, a bad or unreachable scheduler (before
            anything is written), a folder of another sweep or in use by another run, or
            a Dask backend without ``dask.distributed``.
    """
    if scheduler is not None:
        backend = "dask"
        check_scheduler(scheduler)
    check_choice("run_sweep", "backend", backend, BACKENDS)
    workers = default_jobs() if jobs is None else max(1, int(jobs))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with folder_lock(out):
        return _run_locked(spec, out, backend, workers, scheduler, allow_changed, progress)


def _run_locked(
    spec: SweepSpec,
    out: Path,
    backend: str,
    workers: int,
    scheduler: str | None,
    allow_changed: bool,
    progress: bool | None,
) -> SweepResult:
    _check_folder(out, spec, allow_changed)
    folder = out / "tasks"
    tasks: dict[tuple[int, int], Task] = {}
    for c in spec.cells:
        for task in _cell_tasks(c, spec.seeds):
            tasks[(c.index, task.seed)] = task
    unique = {t.key: t for t in tasks.values()}
    loaded: dict[str, tuple[RunResult, ...]] = {}
    rejected: list[str] = []
    for key, task in unique.items():
        path = folder / f"{key}.json"
        try:
            runs = read_task_file(path, task)
        except FileNotFoundError:
            continue
        except TaskFileError as exc:
            rejected.append(str(exc))
            continue
        loaded[key] = runs
    todo = [t for k, t in unique.items() if k not in loaded]
    todo.sort(key=lambda t: -t.cost)  # slow first: the pool does not end on a long tail
    made_folder = not folder.exists()
    manifest_path = out / "sweep.json"
    made_manifest = not manifest_path.exists()
    saved = 0
    try:
        with contextlib.ExitStack() as stack:
            if todo and backend == "dask":
                stack.enter_context(_dask(scheduler, workers))  # connect before any write
                backend = "dask-connected"
            folder.mkdir(parents=True, exist_ok=True)
            remove_stale_temp_files(folder)
            manifest = _manifest(spec, tasks, rejected)
            write_atomic(manifest_path, json.dumps(manifest, indent=1).encode())
            bar = Progress(len(todo), "task", "tasks (cell x seed)", progress)
            try:
                for key, runs in _execute_connected(todo, backend, workers, scheduler):
                    data = encode_task(key, runs)
                    write_atomic(folder / f"{key}.json", data)
                    saved += 1
                    loaded[key] = decode_task(data, unique[key], str(folder / f"{key}.json"))
                    bar.update(f"seed {unique[key].seed}, {len(runs)} designs")
            finally:
                bar.close()
    except BaseException:
        if saved == 0:  # a failed start leaves nothing behind (a started run is resumable)
            if made_manifest:
                manifest_path.unlink(missing_ok=True)
            if made_folder:
                with contextlib.suppress(OSError):
                    folder.rmdir()
        raise
    by_cell = {
        c.index: {s: loaded[tasks[(c.index, s)].key] for s in spec.seeds} for c in spec.cells
    }
    return SweepResult(spec, by_cell, len(todo), len(unique), len(rejected))


def _execute_connected(
    todo: list[Task], backend: str, jobs: int, scheduler: str | None
) -> Iterator[tuple[str, tuple[RunResult, ...]]]:
    if not todo:
        return
    if backend == "dask-connected":  # the client is already connected (_run_locked)
        yield from map_unordered(run_task, todo, jobs, backend="joblib")
        return
    yield from _execute(todo, backend, jobs, scheduler)
