"""Parameter sweeps of the paper's experiment: ``sgreward sweep SWEEP.toml --out DIR``.

A sweep file names a base config, the fields to vary and the seeds
(:mod:`sgreward.sweep.spec`); :func:`run_sweep` runs one task per (cell, seed) on joblib's
loky processes or on Dask, resumably (:mod:`sgreward.sweep.run`); :func:`write_sweep`
writes ``results.csv``, ``sweep.md`` and a plot per varied field
(:mod:`sgreward.sweep._report`)::

    from sgreward.sweep import load_sweep, run_sweep, write_sweep

    spec = load_sweep("configs/sweeps/sensitivity.toml")
    result = run_sweep(spec, "results/sensitivity", jobs=2)
    write_sweep(result, "results/sensitivity")
"""

from __future__ import annotations

from sgreward.sweep._report import cell_summaries, result_rows, write_sweep
from sgreward.sweep.run import BACKENDS, SweepResult, Task, run_sweep, run_task
from sgreward.sweep.spec import MODES, Cell, SweepSpec, load_sweep, sweep_from_dict

__all__ = [
    "BACKENDS",
    "MODES",
    "Cell",
    "SweepResult",
    "SweepSpec",
    "Task",
    "cell_summaries",
    "load_sweep",
    "result_rows",
    "run_sweep",
    "run_task",
    "sweep_from_dict",
    "write_sweep",
]
