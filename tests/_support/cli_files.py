"""Files the command-line and sweep tests write (a CSV log, sweep and search files)."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

#: The sensor columns of :func:`write_log` (the paper's sensors).
NAMES = ("vibration", "temperature", "collision")

TINY_VARY = """
[sweep]
seeds = 2
methods = ["Manual2", "PropSGR"]

[settings]
trials = {trials}
probes = 3

[vary]
gamma_e = {values}
"""

#: A tiny search of the search tests (3 trials over two readings).
SEARCH_TOY = """
[search]
trials = 3
seeds = 2
confirm_seeds = 2
confirm_top = 1
sampler_seed = 5

[settings]
trials = 6
max_steps = 20
probes = 2

[space]
delta_scope = ["run", "episode"]
"experiment.truncation" = ["bootstrap", "terminal"]
"""

#: A two-seed sweep of two designs over ``gamma_e`` (``{trials}``, ``{methods}``).
METHODS_SWEEP = """
[sweep]
seeds = 2
methods = {methods}

[settings]
trials = {trials}
probes = 3

[vary]
gamma_e = [0.01, 0.02]
"""

#: A one-seed, one-task sweep of a few trials.
ONE_TASK_SWEEP = """
[sweep]
seeds = 1

[settings]
trials = 3
max_steps = 20
probes = 2

[vary]
delta_scope = ["run"]
"""


def log_rows(n: int, seed: int = 3) -> list[list[str]]:
    """``n`` data rows: a time, a note and the three sensors."""
    rng = np.random.default_rng(seed)
    return [
        [f"{0.02 * i:.2f}", "ok", f"{rng.uniform(1, 9):.3f}", f"{rng.uniform(20, 70):.3f}", "0"]
        for i in range(n)
    ]


def write_log(path: Path, rows: list[list[str]], raw: dict[int, str] | None = None) -> Path:
    """A log of ``rows``; ``raw[i]`` replaces data row ``i`` by a literal line."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["time", "note", *NAMES])
    for i, row in enumerate(rows):
        if raw and i in raw:
            buf.write(raw[i] + "\n")
        else:
            w.writerow(row)
    path.write_text(buf.getvalue(), encoding="utf-8")
    return path


def write_sweep(
    tmp_path: Path, trials: int = 40, values: str = "[0.01, 0.02]", name: str = "t"
) -> Path:
    """A two-seed sweep file over ``gamma_e`` (:data:`TINY_VARY`)."""
    path = tmp_path / f"{name}.toml"
    path.write_text(TINY_VARY.format(trials=trials, values=values))
    return path


def one_line(err: str) -> str:
    """The one line of ``err`` (fails unless there is exactly one)."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def write_methods_sweep(
    tmp_path: Path, trials: int = 50, methods: str = '["Manual2", "PropSGR"]'
) -> Path:
    """:data:`METHODS_SWEEP` with these trials and designs, as ``tmp_path / "tiny.toml"``."""
    path = tmp_path / "tiny.toml"
    path.write_text(METHODS_SWEEP.format(trials=trials, methods=methods))
    return path
