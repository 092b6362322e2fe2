"""Progress of long runs: a bar on a terminal, one line per finished unit elsewhere.

A log file, ``tee`` or CI show no tqdm bar, so there :class:`Progress` writes one line per
finished unit (a run, a task, a sensor) to stderr with the elapsed time and an estimate of
what remains: ``[  12.3 s] run 3 of 40: PropSGR seed 2, ideal path; about 2.5 min left``.
Inside a unit that runs long (a run of many trials), :class:`RunClock` adds a line every
few seconds once it has run for a while.
"""

from __future__ import annotations

import sys
import time
from typing import IO, Any

from tqdm.auto import tqdm

__all__ = ["Progress", "RunClock"]


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


class Progress:
    """Count finished units of a known total.

    Args:
        total: Units to finish.
        unit: What a unit is (``"run"``, ``"task"``), for the lines.
        desc: The bar's title.
        enabled: True: always show; False: never; None: a bar on a terminal, else lines.
        stream: Where lines go (default: stderr).
    """

    def __init__(
        self,
        total: int,
        unit: str,
        desc: str,
        enabled: bool | None = None,
        stream: IO[str] | None = None,
    ):
        self.total, self.unit, self.done = total, unit, 0
        self.stream = sys.stderr if stream is None else stream
        self.start = time.perf_counter()
        tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.bar: Any = None
        self.lines = enabled is not False and not tty
        if enabled is not False and tty:
            self.bar = tqdm(total=total, desc=desc, unit=unit, file=self.stream)

    def update(self, what: str = "") -> None:
        """One more unit finished; ``what`` says which (and how it went)."""
        self.done += 1
        if self.bar is not None:
            self.bar.set_postfix_str(what)
            self.bar.update(1)
            return
        if not self.lines:
            return
        elapsed = time.perf_counter() - self.start
        left = elapsed / self.done * (self.total - self.done)
        tail = f"; about {_duration(left)} left" if self.done < self.total else "; done"
        detail = f": {what}" if what else ""
        print(
            f"[{elapsed:7.1f} s] {self.unit} {self.done} of {self.total}{detail}{tail}",
            file=self.stream,
            flush=True,
        )

    def close(self) -> None:
        """Close the bar (lines need no closing)."""
        if self.bar is not None:
            self.bar.close()


class RunClock:
    """Progress inside one long unit (the trials of a run), as lines on stderr.

    Silent for the first ``after`` seconds (most units end sooner); then one line at most
    every ``every`` seconds: ``[  20.0 s] PropSGR seed 2: trial 250 of 500; about 20 s left``.

    Args:
        what: The unit (``"PropSGR seed 2"``).
        total: Its steps (trials).
        step: What a step is.
        after: Seconds before the first line.
        every: Seconds between lines.
        stream: Where lines go (default: stderr).
    """

    def __init__(
        self,
        what: str,
        total: int,
        step: str = "trial",
        after: float = 10.0,
        every: float = 10.0,
        stream: IO[str] | None = None,
    ):
        self.what, self.total, self.step = what, total, step
        self.after, self.every = after, every
        self.stream = sys.stderr if stream is None else stream
        self.start = self.last = time.perf_counter()

    def __call__(self, done: int) -> None:
        """``done`` steps of ``total`` are finished."""
        now = time.perf_counter()
        elapsed = now - self.start
        if elapsed < self.after or now - self.last < self.every or done <= 0:
            return
        self.last = now
        left = elapsed / done * (self.total - done)
        print(
            f"[{elapsed:7.1f} s] {self.what}: {self.step} {done} of {self.total}; "
            f"about {_duration(left)} left",
            file=self.stream,
            flush=True,
        )
