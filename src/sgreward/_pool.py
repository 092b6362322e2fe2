"""The package's one process pool: joblib's loky (or Dask, through joblib's backends).

:func:`map_unordered` runs a picklable function over tasks in ``jobs`` loky worker
processes and yields results as they finish; ``sgreward reproduce`` and ``sgreward sweep``
(and so ``sgreward search``) run on it. Whatever ends the loop early (an error, Ctrl-C,
SIGTERM turned into :class:`~sgreward.errors.Terminated`) makes joblib stop every worker
before it propagates.

:func:`loky_worker_init` is every worker's initializer: loky starts its workers from
whichever thread submits (and restarts them from its manager thread), and
``PR_SET_PDEATHSIG`` fires when the *thread* that started a process ends, so a watchdog
thread compares ``os.getppid()`` with the parent's id and exits the worker once the parent
is gone (SIGKILL included). loky's resource tracker then exits too: it stops when the last
holder of its pipe (the parent and the workers) is gone.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

__all__ = ["loky_worker_init", "map_unordered"]

T = TypeVar("T")
R = TypeVar("R")


def _watch_ppid(parent: int, interval: float) -> None:
    while os.getppid() == parent:
        time.sleep(interval)
    os._exit(1)  # the parent is gone: we were handed to init (or a subreaper)


def loky_worker_init(parent: int, interval: float = 0.2) -> None:
    """Make a loky worker exit when ``parent`` (the process that started it) is gone.

    A daemon thread polls ``os.getppid()`` every ``interval`` seconds; a worker whose
    parent died before this ran exits at once. Signals are left as loky sets them.
    """
    if os.getppid() != parent:
        os._exit(1)
    threading.Thread(
        target=_watch_ppid, args=(parent, interval), name="sgreward-parent-watch", daemon=True
    ).start()


def map_unordered(
    fn: Callable[[T], R], tasks: Iterable[T], jobs: int, backend: str = "loky"
) -> Iterator[R]:
    """``fn`` over ``tasks`` in ``jobs`` workers, results in completion order.

    Args:
        fn: A module-level (picklable) function.
        tasks: Picklable arguments, one call each.
        jobs: Worker processes; 1 runs in this process, in order.
        backend: ``"loky"`` (this machine's processes, each watching this one), or
            ``"joblib"``: whatever backend the caller configured around the call
            (``joblib.parallel_config``, e.g. a connected Dask client), all its workers.

    Yields:
        Each call's result as soon as it is ready. An exception of a call is raised here.
    """
    items = list(tasks)
    if not items:
        return
    if backend == "loky" and jobs <= 1:
        yield from (fn(item) for item in items)
        return
    from joblib import Parallel, delayed

    options: dict[str, Any] = {"return_as": "generator_unordered"}
    if backend == "loky":
        options.update(
            n_jobs=min(jobs, len(items)),
            backend="loky",
            initializer=loky_worker_init,  # each worker exits when this process is gone
            initargs=(os.getpid(),),
        )
    else:
        options["n_jobs"] = -1
    try:
        with _ManagerThreadErrors():
            yield from Parallel(**options)(delayed(fn)(item) for item in items)
    except RuntimeError as exc:
        # A signal that lands while loky starts its manager thread makes loky's own abort
        # fail ("cannot join thread before it is started"): the signal is what happened.
        cause = exc.__context__
        if isinstance(cause, BaseException) and not isinstance(cause, Exception):
            raise cause from None
        raise


class _ManagerThreadErrors:
    """Hold back what loky's manager thread raises while a run is stopped by a signal.

    A signal that stops a run races loky's own abort: its manager thread may find a work
    item gone (``KeyError`` in ``add_call_item_to_queue``) and print a traceback beside the
    command line's one-line message. Inside this context such an error is kept; it is
    reported as before when the run ends any other way, and dropped after a signal
    (``KeyboardInterrupt``, :class:`~sgreward.errors.Terminated`: what happened is the
    signal).
    """

    THREAD = "ExecutorManagerThread"  # loky's name for it

    def __enter__(self) -> _ManagerThreadErrors:
        self.held: list[Any] = []
        self.previous = threading.excepthook
        threading.excepthook = self._hook
        return self

    def _hook(self, args: Any) -> None:
        if args.thread is not None and args.thread.name == self.THREAD:
            self.held.append(args)
        else:
            self.previous(args)

    def __exit__(self, kind: type[BaseException] | None, *rest: object) -> None:
        threading.excepthook = self.previous
        stopped = kind is not None and not issubclass(kind, Exception)
        for args in [] if stopped else self.held:
            self.previous(args)
