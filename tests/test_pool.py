"""The process pool (sgreward._pool): loky's manager thread after a signal."""

from __future__ import annotations

import contextlib
import threading
from typing import Any

import pytest

from sgreward import _pool
from sgreward.errors import Terminated


def _crash() -> None:
    raise KeyError(1)  # what loky's manager thread raises when a signal races its abort


@pytest.mark.parametrize(
    ("stop", "shown"),
    [(KeyboardInterrupt, False), (Terminated, False), (ValueError, True), (None, True)],
)
def test_loky_manager_thread_errors_are_dropped_after_a_signal_and_reported_otherwise(
    stop: type[BaseException] | None, shown: bool
) -> None:
    reported: list[Any] = []

    def record(args: Any) -> None:
        reported.append(args)

    previous = threading.excepthook
    threading.excepthook = record
    expected = pytest.raises(stop) if stop is not None else contextlib.nullcontext()
    try:
        with expected, _pool._ManagerThreadErrors():
            for name in ("ExecutorManagerThread", "another thread"):
                thread = threading.Thread(target=_crash, name=name)
                thread.start()
                thread.join()
            assert [a.thread.name for a in reported] == ["another thread"]  # at once
            if stop is not None:
                raise stop()
        assert threading.excepthook is record  # put back
    finally:
        threading.excepthook = previous
    names = [a.thread.name for a in reported]
    assert names == (["another thread", "ExecutorManagerThread"] if shown else ["another thread"])
