"""Benchmarks of the fast engine against the plain reference implementation.

Prints, measured in this run on this machine:

(a) sensor inputs per second of the batch evaluator, fast and reference, and their ratio;
(b) wall time of one seed of the full paper experiment (4 designs x 1000 trials) per engine
    (the reference engine extrapolated from a measured fraction of the trials, said so);
(c) how the fast engine's cost grows with the number of sensors and inputs per action;
(d) wall time and peak memory of the default 10-seed ``sgreward reproduce`` (skip: --quick).

Usage: ``python benchmarks/run.py [--quick]`` (``make bench`` runs the full set).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import sgreward
from sgreward import PredictorSpec, RewardGenerator, SensorSpec
from sgreward.envs import default_map
from sgreward.experiment import ExperimentSettings, run_experiment, run_one
from sgreward.testing.reference import ReferenceGenerator


def paper_like_blocks(
    rng: np.random.Generator, n_actions: int, n_inputs: int = 100
) -> list[np.ndarray]:
    """Blocks like the experiment's: two terrain halves, Eq. 20 noise, occasional collisions."""
    out = []
    half = n_inputs // 2
    for _ in range(n_actions):
        vib = np.repeat(rng.choice([2.0, 8.0], 2), [half, n_inputs - half]) + 0.5 * rng.uniform(
            -1, 1, n_inputs
        )
        temp = np.repeat(rng.choice([20.0, 70.0], 2), [half, n_inputs - half])
        coll = np.zeros(n_inputs)
        if rng.random() < 0.2:
            coll[half:] = 1.0
        out.append(np.column_stack([vib, temp, coll]))
    return out


def time_generator(gen: object, blocks: list[np.ndarray]) -> float:
    start = time.perf_counter()
    for block in blocks:
        gen.evaluate_action(block)  # type: ignore[attr-defined]
    return time.perf_counter() - start


def bench_throughput(cfg: sgreward.SGRConfig) -> dict[str, float]:
    rng = np.random.default_rng(0)
    warm = paper_like_blocks(rng, 5)
    fast_blocks = paper_like_blocks(rng, 2000)
    ref_blocks = fast_blocks[:60]
    fast = RewardGenerator.from_config(cfg)
    time_generator(fast, warm)  # compile
    t_fast = time_generator(fast, fast_blocks)
    ref = ReferenceGenerator.from_config(cfg)
    time_generator(ref, warm)
    t_ref = time_generator(ref, ref_blocks)
    n_fast = sum(b.size for b in fast_blocks)
    n_ref = sum(b.size for b in ref_blocks)
    return {"fast_inputs_per_s": n_fast / t_fast, "reference_inputs_per_s": n_ref / t_ref}


def bench_experiment(cfg: sgreward.SGRConfig, ref_trials: int) -> dict[str, object]:
    grid = default_map()
    out: dict[str, object] = {}
    full = ExperimentSettings(trials=1000, probes=20, seeds=(0,))
    run_one("PropSGR", 0, ExperimentSettings(trials=2, probes=1), cfg, grid)  # compile
    per_design = {}
    for method in full.methods:
        start = time.perf_counter()
        run = run_one(method, 0, full, cfg, grid)
        per_design[method] = (time.perf_counter() - start, int(run.actions.sum()))
    out["fast_per_design_s"] = {m: round(t, 2) for m, (t, _) in per_design.items()}
    out["fast_actions"] = {m: a for m, (_, a) in per_design.items()}
    out["fast_total_s"] = sum(t for t, _ in per_design.values())
    # The goal's figure: one seed, all four designs, on the machine's cores (2 here).
    start = time.perf_counter()
    run_experiment(full, cfg, grid, jobs=os.cpu_count(), progress=False)
    out["fast_one_seed_all_cores_s"] = time.perf_counter() - start
    # Reference: the same SGR designs for the first `ref_trials` trials, timed per action,
    # extrapolated to the fast engine's action counts of the full run.
    part = ExperimentSettings(trials=ref_trials, probes=1, seeds=(0,), engine="reference")
    part_fast = ExperimentSettings(trials=ref_trials, probes=1, seeds=(0,))
    ref_total = 0.0
    ratios = {}
    python_loop = {}
    for method in ("PrevSGR", "PropSGR"):
        start = time.perf_counter()
        r = run_one(method, 0, part, cfg, grid)
        t_ref = time.perf_counter() - start
        start = time.perf_counter()
        f = run_one(method, 0, part_fast, cfg, grid)
        t_fast = time.perf_counter() - start
        start = time.perf_counter()
        py = run_one(method, 0, part_fast, cfg, grid, compiled=False)
        t_py = time.perf_counter() - start
        assert f.actions.tolist() == r.actions.tolist() == py.actions.tolist(), "diverged"
        per_action_ref = t_ref / r.actions.sum()
        ratios[method] = float((t_ref / r.actions.sum()) / (t_fast / f.actions.sum()))
        python_loop[method] = float(t_py / t_fast)
        ref_total += per_action_ref * per_design[method][1]
    manual = sum(per_design[m][0] for m in ("Manual1", "Manual2"))
    out["reference_total_s_extrapolated"] = ref_total + manual
    out["reference_over_fast_per_action"] = {m: round(v, 1) for m, v in ratios.items()}
    out["python_loop_over_compiled"] = {m: round(v, 1) for m, v in python_loop.items()}
    out["reference_measured_trials"] = ref_trials
    return out


def bench_scaling() -> list[tuple[int, int, float]]:
    rows = []
    rng = np.random.default_rng(1)
    for n_sensors in (1, 4, 16, 64):
        specs = [
            SensorSpec(
                f"s{i}", 0.0, 10.0, delta0=5.0, predictor=PredictorSpec(window=5, history=100)
            )
            for i in range(n_sensors)
        ]
        for n_inputs in (10, 100, 1000):
            gen = RewardGenerator(specs)
            blocks = [
                np.repeat(
                    rng.choice([2.0, 8.0], (2, n_sensors)),
                    [n_inputs // 2, n_inputs - n_inputs // 2],
                    axis=0,
                )
                + 0.5 * rng.uniform(-1, 1, (n_inputs, n_sensors))
                for _ in range(12)
            ]
            time_generator(gen, blocks[:2])
            t = time_generator(gen, blocks[2:])
            rows.append((n_sensors, n_inputs, t / 10))
    return rows


def bench_reproduce() -> dict[str, object]:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "sgreward.cli", "reproduce", "--out", tmp, "--no-progress"]
        start = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - start
        info = json.loads((Path(tmp) / "run.json").read_text())
    return {"wall_s": round(wall, 1), "peak_rss_mb": info["peak_rss_mb"], "jobs": info["jobs"]}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--quick", action="store_true", help="skip (d), the full 10-seed reproduction"
    )
    parser.add_argument(
        "--ref-trials", type=int, default=20, help="trials measured on the reference engine"
    )
    args = parser.parse_args()
    cfg = sgreward.paper_config()
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, numpy {np.__version__}"
    )

    a = bench_throughput(cfg)
    print("\n(a) batch evaluator, paper config (3 sensors, SVR refit every action, L=5, H=100)")
    print(f"    fast      {a['fast_inputs_per_s']:>12,.0f} sensor inputs/s")
    print(f"    reference {a['reference_inputs_per_s']:>12,.0f} sensor inputs/s")
    print(f"    ratio     {a['fast_inputs_per_s'] / a['reference_inputs_per_s']:>12.1f}x")

    b = bench_experiment(cfg, args.ref_trials)
    print("\n(b) one seed of the paper experiment (4 designs x 1000 trials; per design: one core)")
    for method, seconds in b["fast_per_design_s"].items():  # type: ignore[union-attr]
        print(f"    fast {method:8s} {seconds:8.2f} s  ({b['fast_actions'][method]:,} actions)")  # type: ignore[index]
    print(f"    fast total       {b['fast_total_s']:8.2f} s")
    print(
        f"    fast, one seed on all {os.cpu_count()} cores (run_experiment, incl. probes): "
        f"{b['fast_one_seed_all_cores_s']:.2f} s wall"
    )
    print(
        f"    reference total  {b['reference_total_s_extrapolated']:8.1f} s  (extrapolated: "
        f"per-action time measured on the first {b['reference_measured_trials']} trials "
        "of PrevSGR and PropSGR)"
    )
    print(f"    reference/fast per SGR action: {b['reference_over_fast_per_action']}")
    print(
        "    fast engine through the Python loop (Gymnasium wrappers) / compiled loop, "
        f"same trials: {b['python_loop_over_compiled']}"
    )

    print("\n(c) fast engine, ms per action by sensors x inputs per action (SVR on every sensor)")
    rows = bench_scaling()
    inputs = sorted({r[1] for r in rows})
    print("    sensors " + "".join(f"{n:>12d}" for n in inputs))
    for s in sorted({r[0] for r in rows}):
        cells = {r[1]: r[2] for r in rows if r[0] == s}
        print(f"    {s:7d} " + "".join(f"{cells[n] * 1e3:12.3f}" for n in inputs))
    per_input = [r[2] / (r[0] * r[1]) * 1e6 for r in rows]
    print(f"    microseconds per sensor input: min {min(per_input):.2f}, max {max(per_input):.2f}")

    if not args.quick:
        d = bench_reproduce()
        print(
            f"\n(d) default `sgreward reproduce` (10 seeds, {d['jobs']} jobs): "
            f"{d['wall_s']} s wall, peak RSS {d['peak_rss_mb']} MB (largest process)"
        )


if __name__ == "__main__":
    main()
