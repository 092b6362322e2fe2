"""Score the paper's open readings against its own Tables 5-7 (the reconstruction study).

Every combination of the training-side readings (predictor units, collision duration,
map, gamma_e) is run for a few seeds with all four designs; each run measures both label
readings and both probe timings, so every training combination is scored under the four
(label, probe) readings at no extra cost. For each reading the script reports Table 5's
reward MAE and Tables 6-7's M_E MAE for both SGR designs, their mean (the score, lower is
closer; :mod:`sgreward.experiment.fidelity`), and the four claims of Figs. 3-4.

Results are written per training combination (``DIR/runs/<key>.json``), so an interrupted
study resumes where it stopped; ``DIR/reconstruction.md`` and ``.csv`` hold the table.

Usage: ``python benchmarks/reconstruction.py [--seeds 3] [--jobs 2] [--out DIR]``
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import itertools
import json
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

import sgreward
from sgreward._parallel import map_unordered
from sgreward.envs import named_map
from sgreward.experiment import ExperimentSettings
from sgreward.experiment.fidelity import branch_tables, fidelity
from sgreward.experiment.probes import LABEL_READINGS, PROBE_TIMINGS
from sgreward.experiment.report import summarize
from sgreward.experiment.runner import ExperimentResult, RunResult, run_one
from sgreward.experiment.settings import Readings

FACTORS: dict[str, tuple[Any, ...]] = {
    "units": ("range", "raw"),
    "collision": ("second_half", "whole"),
    "map": ("paper", "branch-only", "minimal"),
    "gamma_e": (0.005, 0.01, 0.02, 0.04),
}


def _config(units: str, gamma_e: float) -> sgreward.SGRConfig:
    base = sgreward.paper_config()
    sensors = tuple(
        dataclasses.replace(s, predictor=dataclasses.replace(s.predictor, units=units))
        for s in base.sensors
    )
    return base.replace(sensors=sensors, gamma_e=gamma_e)


def _key(combo: dict[str, Any]) -> str:
    return "_".join(f"{k}={v}" for k, v in combo.items())


def _task(args: tuple[str, int, ExperimentSettings, sgreward.SGRConfig, Any, str]) -> Any:
    method, seed, settings, config, grid, key = args
    return key, run_one(method, seed, settings, config, grid)


def _score(combo: dict[str, Any], runs: list[RunResult], settings: ExperimentSettings,
           config: sgreward.SGRConfig, grid: Any) -> list[dict[str, Any]]:  # fmt: skip
    rows = []
    for label, probe in itertools.product(LABEL_READINGS, PROBE_TIMINGS):
        readings = dataclasses.replace(settings.readings, label=label, probe=probe)
        s = dataclasses.replace(settings, readings=readings)
        result = ExperimentResult(s, config, grid, tuple(runs))
        summary = summarize(result)
        fid = fidelity(branch_tables(result, readings), summary["methods"])
        rows.append({**combo, "label": label, "probe": probe, **_flat(fid)})
    return rows


def _flat(fid: dict[str, Any]) -> dict[str, Any]:
    out = {
        "reward_mae_prev": fid["reward_mae"].get("PrevSGR"),
        "reward_mae_prop": fid["reward_mae"].get("PropSGR"),
        "eval_mae_prev": fid["evaluation_mae"].get("PrevSGR"),
        "eval_mae_prop": fid["evaluation_mae"].get("PropSGR"),
        "manual2_mae": fid.get("manual2_mae"),
        "score": fid["score"],
    }
    out.update({k: v for k, v in fid["claims"].items()})
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--trials", type=int, default=1000)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("results/reconstruction"))
    for name, values in FACTORS.items():
        parser.add_argument(f"--{name.replace('_', '-')}", nargs="+", default=None,
                            type=float if name == "gamma_e" else str,
                            help=f"values of {name} (default: {' '.join(map(str, values))})")  # fmt: skip
    args = parser.parse_args()
    levels = {k: tuple(getattr(args, k) or v) for k, v in FACTORS.items()}
    (args.out / "runs").mkdir(parents=True, exist_ok=True)
    combos = [dict(zip(levels, c, strict=True)) for c in itertools.product(*levels.values())]
    todo = [c for c in combos if not (args.out / "runs" / f"{_key(c)}.json").exists()]
    seeds = tuple(range(args.seeds))
    prepared: dict[str, Any] = {}
    flat = []
    for combo in todo:
        readings = Readings(collision=combo["collision"], map=combo["map"])
        settings = ExperimentSettings(trials=args.trials, seeds=seeds, readings=readings)
        config = _config(combo["units"], combo["gamma_e"])
        grid = named_map(combo["map"])
        key = _key(combo)
        prepared[key] = (combo, settings, config, grid, [])
        for method in settings.methods:
            flat += [(method, seed, settings, config, grid, key) for seed in seeds]
    # the slow raw-units SGR runs first, so that the pool does not end on a long tail
    flat.sort(key=lambda t: (prepared[t[5]][0]["units"] != "raw", t[0].startswith("Manual")))
    start = time.perf_counter()
    expected = {k: len(v[1].methods) * len(seeds) for k, v in prepared.items()}
    with tqdm(total=len(flat), desc="runs", unit="run") as bar:
        for key, run in map_unordered(_task, flat, args.jobs):
            combo, settings, config, grid, runs = prepared[key]
            runs.append(run)
            bar.update(1)
            if len(runs) == expected[key]:
                runs.sort(key=lambda r: (settings.methods.index(r.method), r.seed))
                rows = _score(combo, runs, settings, config, grid)
                (args.out / "runs" / f"{key}.json").write_text(json.dumps(rows, indent=1))
    rows = []
    for combo in combos:
        path = args.out / "runs" / f"{_key(combo)}.json"
        if path.exists():
            rows.extend(json.loads(path.read_text()))
    write_tables(rows, args.out, time.perf_counter() - start, args)


def _fmt(v: Any) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4f}"
    return str(v)


def write_tables(rows: list[dict[str, Any]], out: Path, seconds: float, args: Any) -> None:
    rows = sorted(rows, key=lambda r: (r["score"] is None, r["score"] or 0.0))
    with open(out / "reconstruction.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    cols = ["units", "collision", "map", "gamma_e", "label", "probe", "reward_mae_prev",
            "reward_mae_prop", "eval_mae_prev", "eval_mae_prop", "score", "all_converge",
            "manual_faster", "prevsgr_deviates", "propsgr_ideal"]  # fmt: skip
    lines = [
        "# Reconstruction study: the paper's open readings scored against Tables 5-7",
        "",
        f"{args.seeds} seeds x {args.trials} trials per training combination; "
        f"{len(rows)} readings; this run took {seconds / 60:.1f} min. Sorted by score "
        "(the mean of the four MAEs; lower is closer to the paper).",
        "",
        "| " + " | ".join(cols) + " |",
        "|" + "---|" * len(cols),
    ]
    lines += ["| " + " | ".join(_fmt(r[c]) for c in cols) + " |" for r in rows]
    (out / "reconstruction.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines[:16]))


if __name__ == "__main__":
    main()
