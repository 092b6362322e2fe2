"""Sensitivity of the reproduction to the choices the paper leaves open.

Varies one choice at a time from ``configs/paper.toml`` and the default map: gamma_e
(Eq. 12), the SVR window L and history H (Eqs. 5-6), rho (Eq. 16), and the map (Fig. 2:
``configs/maps/branch-only.txt``, the other table-consistent extreme); runs the chosen
designs over a few seeds at the paper's settings (1000 trials) and writes a markdown table
of which of the paper's conclusions hold: the branch rankings of Tables 5-7 and the
learned paths of Fig. 4.

Usage: ``python benchmarks/sensitivity.py [--seeds K] [--trials N] [--methods ...]
[--map FILE] [--out FILE]``; ``--map`` runs every variant on that map instead.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import sgreward
from sgreward.envs import default_map, load_map
from sgreward.experiment import ExperimentSettings, run_experiment
from sgreward.experiment.report import summarize

BRANCH_ONLY_MAP = Path(__file__).resolve().parent.parent / "configs" / "maps" / "branch-only.txt"

#: (name, config changes, map file or None for the run's map).
VARIANTS: list[tuple[str, dict[str, float], Path | None]] = [
    ("paper.toml (gamma_e=0.02, L=5, H=100, rho=1)", {}, None),
    ("gamma_e = 0.005", {"gamma_e": 0.005}, None),
    ("gamma_e = 0.05", {"gamma_e": 0.05}, None),
    ("L = 3", {"window": 3}, None),
    ("L = 10", {"window": 10}, None),
    ("H = 50", {"history": 50}, None),
    ("H = 200", {"history": 200}, None),
    ("rho = 0.1", {"rho": 0.1}, None),
    ("rho = 0.3", {"rho": 0.3}, None),
    ("rho = 3", {"rho": 3.0}, None),
    ("map: configs/maps/branch-only.txt", {}, BRANCH_ONLY_MAP),
]


def variant_config(base: sgreward.SGRConfig, change: dict[str, float]) -> sgreward.SGRConfig:
    cfg = base
    if "gamma_e" in change:
        cfg = cfg.replace(gamma_e=change["gamma_e"])
    if "rho" in change:
        cfg = cfg.replace(logarithmic=sgreward.LogarithmicIntegration(rho=change["rho"]))
    for key in ("window", "history"):
        if key in change:
            sensors = tuple(
                dataclasses.replace(
                    s, predictor=dataclasses.replace(s.predictor, **{key: int(change[key])})
                )
                for s in cfg.sensors
            )
            cfg = cfg.replace(sensors=sensors)
    return cfg


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--trials", type=int, default=1000)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--methods", nargs="+", default=["PrevSGR", "PropSGR"])
    parser.add_argument("--map", type=Path, default=None, help="map file (default: the paper's)")
    parser.add_argument("--out", type=Path, default=Path("results/sensitivity.md"))
    args = parser.parse_args()
    base = sgreward.paper_config()
    grid = default_map() if args.map is None else load_map(args.map)
    settings = ExperimentSettings(
        trials=args.trials,
        seeds=tuple(range(args.seeds)),
        methods=tuple(args.methods),
        probes=10,
    )
    lines = [
        f"# Sensitivity ({args.seeds} seeds, {args.trials} trials, one change at a time)",
        "",
        "Columns per design: share of seeds whose greedy path is the ideal one / reaches the goal;",
        "(5,b)>(3,b) and (3,f)>(5,f): whether the mean probed branch rewards rank as the paper's",
        "ideal path needs; mean actions over the last 100 trials.",
        "",
        "| variant | "
        + " | ".join(
            f"{m} ideal / goal | {m} (5,b)>(3,b), (3,f)>(5,f) | {m} last-100" for m in args.methods
        )
        + " |",
        "|---" * (1 + 3 * len(args.methods)) + "|",
    ]
    start = time.perf_counter()
    for name, change, map_file in VARIANTS:
        variant_grid = grid if map_file is None else load_map(map_file)
        result = run_experiment(
            settings, variant_config(base, change), variant_grid, jobs=args.jobs, progress=False
        )
        methods = summarize(result)["methods"]
        cells = []
        for m in args.methods:
            s = methods[m]
            ranks = ", ".join("yes" if v else "no" for v in s["rankings"].values())
            cells += [
                f"{s['ideal_path_fraction']:.0%} / {s['reached_goal_fraction']:.0%}",
                ranks,
                f"{s['final_actions_mean']:.1f}",
            ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
        print(lines[-1], f"({time.perf_counter() - start:.0f} s)", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
