"""Per-task overhead of ``sgreward sweep`` on each backend, for a 100-task sweep of tiny runs.

The sweep: one design (Manual1), 1 trial, 1 probe, 100 seeds: 100 tasks of a few
milliseconds each. Each backend runs it into a fresh folder; the overhead per task is
``(wall - in-process compute / workers) / tasks``, where the in-process compute is the same
sweep run with one worker in this process (``--jobs 1``). Startup (loky's workers, Dask's
LocalCluster) is included: it is what a user waits for.

Usage: ``python benchmarks/sweep_overhead.py [--jobs 2] [--tasks 100]``
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from sgreward.sweep import run_sweep, sweep_from_dict


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--tasks", type=int, default=100)
    args = parser.parse_args()
    spec = sweep_from_dict(
        {
            "sweep": {"seeds": args.tasks, "methods": ["Manual1"]},
            "settings": {"trials": 1, "probes": 1},
        }
    )
    runs = [("in-process, 1 worker", "loky", 1), (f"loky, {args.jobs} workers", "loky", args.jobs),
            (f"dask LocalCluster, {args.jobs} workers", "dask", args.jobs)]  # fmt: skip
    walls = {}
    for name, backend, jobs in runs:
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            run_sweep(spec, Path(tmp), backend=backend, jobs=jobs, progress=False)
            walls[name] = time.perf_counter() - start
    compute = walls[runs[0][0]]
    print(f"| backend | wall for {args.tasks} tasks | overhead per task |\n|---|---|---|")
    for name, _, jobs in runs:
        overhead = (walls[name] - compute / jobs) / args.tasks
        print(f"| {name} | {walls[name]:.2f} s | {overhead * 1e3:.1f} ms |")


if __name__ == "__main__":
    main()
