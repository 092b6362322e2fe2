"""Task result files of a sweep: plain JSON data with a digest, checked on every read.

A task file ``DIR/tasks/<key>.json`` holds::

    {"format": "sgreward-task/1", "key": KEY, "sha256": DIGEST, "runs": [RUN, ...]}

where ``DIGEST`` is the SHA-256 of the canonical JSON (sorted keys, no spaces) of
``{"key": KEY, "runs": RUNS}``, and every array of a run is
``{"dtype": "<i8", "shape": [n], "data": [...]}`` (a flat list; floats as Python writes
them, which round-trip exactly). Nothing in a file is ever executed: it is parsed as JSON
and checked field by field against the task it should hold (its key, methods in order,
seed and trials), every dtype from a short list and every shape against its data. A file
that fails any check raises :class:`TaskFileError`; the sweep then runs the task again.

A task's key (:func:`sgreward.sweep.run._cell_tasks`) hashes what it runs and the code
that runs it: :func:`package_digest`, every source file of the installed package (its
modules, maps and configs), so a result is never reused by other code, whichever module
changed.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sgreward.errors import SGRError
from sgreward.experiment.probes import BranchProbe
from sgreward.experiment.runner import RunResult
from sgreward.experiment.settings import ExperimentSettings

__all__ = [
    "FORMAT",
    "Task",
    "TaskFileError",
    "decode_task",
    "encode_task",
    "package_digest",
    "read_task_file",
]


@dataclass(frozen=True)
class Task:
    """One (cell, seed): every design of the cell trained at one seed.

    Attributes:
        key: Hash of what the task runs (its result file is ``tasks/<key>.json``).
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


FORMAT = "sgreward-task/1"
#: dtypes a task file may hold, by kind.
_DTYPES = {"<i8": int, "<i4": int, "<f8": float, "|b1": bool}
_RUN_KEYS = {
    "method",
    "seed",
    "actions",
    "returns",
    "greedy_path",
    "reached_goal",
    "ideal",
    "probes",
    "sensor_names",
}
_PROBE_KEYS = {"label", "rewards", "evaluations", "active"}


#: The package's files that can change a result: its code, its maps and its configs.
_SOURCE_SUFFIXES = (".py", ".txt", ".toml")


def package_digest(root: str | None = None) -> str:
    """SHA-256 of every source file of the package at ``root`` (default: this one, once).

    The files' paths relative to the package, sorted, and their bytes; ``__pycache__``
    is skipped. Part of every task key, so a change to any module (the experiment's
    runner, its probes, a map, not only a compiled kernel) makes every task run again.
    """
    if root is None:
        return _own_digest()
    return _digest(Path(root))


@functools.cache
def _own_digest() -> str:
    return _digest(Path(__file__).resolve().parents[1])


def _digest(base: Path) -> str:
    digest = hashlib.sha256()
    files = sorted(
        p
        for p in base.rglob("*")
        if p.suffix in _SOURCE_SUFFIXES and "__pycache__" not in p.parts and p.is_file()
    )
    for path in files:
        digest.update(path.relative_to(base).as_posix().encode() + b"\0")
        digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


class TaskFileError(SGRError):
    """A task file that is not a valid result of its task (it is not trusted)."""


def _array(a: np.ndarray[Any, Any]) -> dict[str, Any]:
    dtype = a.dtype.newbyteorder("<") if a.dtype.byteorder == ">" else a.dtype
    arr = np.ascontiguousarray(a, dtype=dtype)
    if arr.dtype.str not in _DTYPES:
        raise TypeError(f"task results hold no {arr.dtype} arrays")
    return {"dtype": arr.dtype.str, "shape": list(arr.shape), "data": arr.ravel().tolist()}


def _optional(a: np.ndarray[Any, Any] | None) -> dict[str, Any] | None:
    return None if a is None else _array(a)


def _run(run: RunResult) -> dict[str, Any]:
    return {
        "method": run.method,
        "seed": int(run.seed),
        "actions": _array(run.actions),
        "returns": _array(run.returns),
        "greedy_path": [str(p) for p in run.greedy_path],
        "reached_goal": bool(run.reached_goal),
        "ideal": bool(run.ideal),
        "probes": {
            key: {
                label: {
                    "label": p.label,
                    "rewards": _array(p.rewards),
                    "evaluations": _optional(p.evaluations),
                    "active": _optional(p.active),
                }
                for label, p in probes.items()
            }
            for key, probes in run.probes.items()
        },
        "sensor_names": list(run.sensor_names),
    }


def _canonical(key: str, runs: Any) -> bytes:
    return json.dumps(
        {"key": key, "runs": runs}, sort_keys=True, separators=(",", ":"), allow_nan=True
    ).encode()


def encode_task(key: str, runs: tuple[RunResult, ...]) -> bytes:
    """The bytes of a task file holding ``runs`` (the result of task ``key``)."""
    payload = [_run(r) for r in runs]
    digest = hashlib.sha256(_canonical(key, payload)).hexdigest()
    doc = {"format": FORMAT, "key": key, "sha256": digest, "runs": payload}
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=True).encode()


class _Reader:
    """Checks one parsed file, naming the file and the place of the first problem."""

    def __init__(self, where: str):
        self.where = where

    def fail(self, place: str, detail: str) -> TaskFileError:
        return TaskFileError(f"{self.where}: {place}: {detail}")

    def table(self, obj: object, keys: set[str], place: str) -> dict[str, Any]:
        if not isinstance(obj, dict) or set(obj) != keys:
            found = sorted(obj) if isinstance(obj, dict) else type(obj).__name__
            raise self.fail(place, f"expected the fields {sorted(keys)}, found {found}")
        return obj

    def text(self, obj: object, place: str) -> str:
        if not isinstance(obj, str):
            raise self.fail(place, f"expected text, found {type(obj).__name__}")
        return obj

    def boolean(self, obj: object, place: str) -> bool:
        if not isinstance(obj, bool):
            raise self.fail(place, f"expected true or false, found {type(obj).__name__}")
        return obj

    def array(self, obj: object, place: str, kinds: str, ndim: int) -> np.ndarray[Any, Any]:
        doc = self.table(obj, {"dtype", "shape", "data"}, place)
        dtype, shape, data = doc["dtype"], doc["shape"], doc["data"]
        if dtype not in _DTYPES or np.dtype(dtype).kind not in kinds:
            raise self.fail(place, f"dtype {dtype!r} is not allowed here")
        if (
            not isinstance(shape, list)
            or len(shape) != ndim
            or not all(type(n) is int and n >= 0 for n in shape)
        ):
            raise self.fail(place, f"shape {shape!r} is not {ndim} sizes >= 0")
        if not isinstance(data, list) or len(data) != math.prod(shape):
            raise self.fail(place, f"data does not hold {math.prod(shape)} values")
        kind = _DTYPES[dtype]
        if not all(type(x) is kind for x in data):
            raise self.fail(place, f"data holds values that are not {kind.__name__}")
        try:
            return np.array(data, dtype=dtype).reshape(shape)
        except (OverflowError, ValueError) as exc:
            raise self.fail(place, str(exc)) from None


def decode_task(data: bytes, task: Task, where: str = "task file") -> tuple[RunResult, ...]:
    """The runs a task file holds, checked against ``task``.

    Raises:
        TaskFileError: If the bytes are not a valid, intact result of ``task``.
    """
    r = _Reader(where)
    try:
        doc = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise r.fail("file", f"not a task file ({type(exc).__name__})") from None
    doc = r.table(doc, {"format", "key", "sha256", "runs"}, "file")
    if doc["format"] != FORMAT:
        raise r.fail("format", f"expected {FORMAT!r}, found {doc['format']!r:.40}")
    if doc["key"] != task.key:
        raise r.fail("key", f"holds task {doc['key']!r:.40}, not {task.key!r}")
    try:
        digest = hashlib.sha256(_canonical(task.key, doc["runs"])).hexdigest()
    except (TypeError, ValueError, RecursionError):
        raise r.fail("runs", "cannot be read back") from None
    if doc["sha256"] != digest:
        raise r.fail("sha256", "the digest does not match the content (a changed file)")
    methods = task.settings.methods
    runs = doc["runs"]
    if not isinstance(runs, list) or len(runs) != len(methods):
        raise r.fail("runs", f"expected {len(methods)} runs ({', '.join(methods)})")
    trials = task.settings.trials
    out = []
    for i, raw in enumerate(runs):
        at = f"runs[{i}]"
        run = r.table(raw, _RUN_KEYS, at)
        if run["method"] != methods[i]:
            raise r.fail(f"{at}.method", f"expected {methods[i]!r}")
        if type(run["seed"]) is not int or run["seed"] != task.seed:
            raise r.fail(f"{at}.seed", f"expected {task.seed}")
        actions = r.array(run["actions"], f"{at}.actions", "i", 1)
        returns = r.array(run["returns"], f"{at}.returns", "f", 1)
        if actions.shape != (trials,) or returns.shape != (trials,):
            raise r.fail(at, f"expected {trials} trials")
        path = run["greedy_path"]
        if not isinstance(path, list):
            raise r.fail(f"{at}.greedy_path", "expected a list")
        names = run["sensor_names"]
        if not isinstance(names, list):
            raise r.fail(f"{at}.sensor_names", "expected a list")
        probes_doc = run["probes"]
        if not isinstance(probes_doc, dict):
            raise r.fail(f"{at}.probes", "expected a table")
        probes: dict[str, dict[str, BranchProbe]] = {}
        for key, by_label in probes_doc.items():
            if not isinstance(by_label, dict):
                raise r.fail(f"{at}.probes[{key!r:.40}]", "expected a table")
            probes[key] = {}
            for label, p in by_label.items():
                place = f"{at}.probes[{key!r:.40}][{label!r:.40}]"
                pd = r.table(p, _PROBE_KEYS, place)
                evaluations = pd["evaluations"]
                active = pd["active"]
                probes[key][label] = BranchProbe(
                    r.text(pd["label"], f"{place}.label"),
                    r.array(pd["rewards"], f"{place}.rewards", "f", 1),
                    None
                    if evaluations is None
                    else r.array(evaluations, f"{place}.evaluations", "f", 2),
                    None if active is None else r.array(active, f"{place}.active", "b", 2),
                )
        out.append(
            RunResult(
                method=methods[i],
                seed=task.seed,
                actions=actions,
                returns=returns,
                greedy_path=[r.text(p, f"{at}.greedy_path") for p in path],
                reached_goal=r.boolean(run["reached_goal"], f"{at}.reached_goal"),
                ideal=r.boolean(run["ideal"], f"{at}.ideal"),
                probes=probes,
                sensor_names=tuple(r.text(n, f"{at}.sensor_names") for n in names),
            )
        )
    return tuple(out)


def max_bytes(task: Task) -> int:
    """The largest task file ``task`` can need (a larger one is refused unread)."""
    return (64 << 20) + 200 * task.settings.trials * len(task.settings.methods)


def read_task_file(path: Path, task: Task) -> tuple[RunResult, ...]:
    """Read and check ``path`` (a regular file, not a link, of bounded size).

    Raises:
        FileNotFoundError: If there is no such file (the task has not run).
        TaskFileError: If it is anything but a valid, intact result of ``task``.
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise TaskFileError(f"{path}: cannot open it ({exc.strerror})") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise TaskFileError(f"{path}: not a regular file")
        limit = max_bytes(task)
        if info.st_size > limit:
            raise TaskFileError(f"{path}: {info.st_size} bytes, more than a task needs ({limit})")
        with os.fdopen(fd, "rb", closefd=False) as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise TaskFileError(f"{path}: cannot read it ({exc.strerror})") from None
    finally:
        os.close(fd)
    if len(data) > limit:
        raise TaskFileError(f"{path}: more than a task needs ({limit} bytes)")
    return decode_task(data, task, str(path))
