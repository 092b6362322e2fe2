"""Worker processes that never outlive their parent, for runs over many seeds.

:func:`map_unordered` runs a picklable function over tasks in a
:class:`multiprocessing.pool.Pool` and yields results as they finish. Whatever ends the
loop early (an error, Ctrl-C, SIGTERM turned into :class:`~sgreward.errors.Terminated`)
terminates every worker before it propagates. Workers ignore SIGINT (the parent handles
Ctrl-C for the whole process group and then stops them) and die with their parent even if
it is killed with SIGKILL: on Linux through ``PR_SET_PDEATHSIG``, elsewhere through a
watchdog thread that polls the parent's process id.

:func:`loky_worker_init` is the initializer of the sweeps' joblib/loky workers: loky starts
its workers from whichever thread submits (and restarts them from its manager thread),
and ``PR_SET_PDEATHSIG`` fires when the *thread* that started a process ends, so there a
watchdog thread compares ``os.getppid()`` with the parent's id and exits the worker once
the parent is gone (SIGKILL included). loky's resource tracker then exits too: it stops
when the last holder of its pipe (the parent and the workers) is gone.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.pool
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

__all__ = ["loky_worker_init", "map_unordered", "worker_init"]

T = TypeVar("T")
R = TypeVar("R")

_PR_SET_PDEATHSIG = 1


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # it exists but is not ours to signal, or the platform cannot tell
    return True


def _watch_parent(parent: int) -> None:
    while True:
        if not _alive(parent):
            os._exit(1)
        time.sleep(0.5)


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


def worker_init(parent: int) -> None:
    """Set up a worker process: default SIGTERM, ignored SIGINT, die with ``parent``.

    Where the worker is the parent's own child on Linux (the ``fork`` and ``spawn`` start
    methods), the kernel kills it when the parent dies (``PR_SET_PDEATHSIG``); otherwise
    (``forkserver``, other systems) a watchdog thread polls whether ``parent`` is alive.
    """
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    armed = False
    if sys.platform.startswith("linux") and os.getppid() == parent:
        with contextlib.suppress(OSError, AttributeError):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL) == 0
        if os.getppid() != parent:  # the parent died before the signal was armed
            os._exit(1)
    if not armed:
        threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def map_unordered(fn: Callable[[T], R], tasks: Iterable[T], jobs: int) -> Iterator[R]:
    """``fn`` over ``tasks`` in ``jobs`` worker processes, results in completion order.

    Args:
        fn: A module-level (picklable) function.
        tasks: Picklable arguments, one call each.
        jobs: Worker processes (>= 1).

    Yields:
        Each call's result as soon as it is ready. An exception of a call is raised here.
    """
    items = list(tasks)
    if not items:
        return
    ctx = multiprocessing.get_context()
    pool = ctx.Pool(min(jobs, len(items)), initializer=worker_init, initargs=(os.getpid(),))
    try:
        yield from pool.imap_unordered(fn, items)
        pool.close()
        pool.join()
    finally:
        _stop(pool)


def _stop(pool: multiprocessing.pool.Pool) -> None:
    """Terminate every worker; a second Ctrl-C or SIGTERM cannot interrupt the cleanup."""
    blockable = hasattr(signal, "pthread_sigmask")
    if blockable:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        pool.terminate()  # a no-op after a clean join
        pool.join()
    finally:
        if blockable:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
