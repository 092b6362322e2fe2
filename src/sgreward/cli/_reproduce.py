"""``sgreward reproduce``: the paper's path-learning experiment from the command line."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

from sgreward._io import output_folder
from sgreward.cli._args import bounded_int
from sgreward.engines import ENGINES
from sgreward.envs.maps import MAP_NAMES, resolve_map
from sgreward.experiment.report import write_reproduction
from sgreward.experiment.runner import default_jobs, run_experiment
from sgreward.experiment.settings import METHODS, ExperimentSettings, experiment_config

__all__ = ["MAX_JOBS", "MAX_SEEDS", "add_reproduce_parser", "reproduce"]

#: Most seeds of one reproduction (each trains every design: 1000 are days of work).
MAX_SEEDS = 1000
#: Most worker processes.
MAX_JOBS = 1024

DESCRIPTION = """\
Reproduce section 4 of the paper: Q-learning on the 7x9 grid (Table 1) with four reward
designs (Manual1, Manual2, PrevSGR, PropSGR), each over several seeds. Writes into DIR:
summary.json, tables.md (Tables 4-7, ours beside the paper's), actions_per_trial.png
(Fig. 3), paths.png (Fig. 4), actions_per_trial.csv, probes.csv, config.toml (the resolved
SGR config), map.txt and run.json (wall time). Nothing is written until the run is
complete; the same seeds give a byte-identical summary.json whatever --jobs is.
"""


def add_reproduce_parser(sub: Any) -> None:
    """Register ``reproduce`` on an ``argparse`` sub-parser collection."""
    p = sub.add_parser(
        "reproduce",
        help="run the paper's path-learning experiment and write its tables and figures",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--trials",
        type=bounded_int(1, 10**6, "a run's length"),
        default=1000,
        help="trials per run (Table 1: 1000; at most 10^6)",
    )
    p.add_argument(
        "--seeds",
        type=bounded_int(1, MAX_SEEDS, "each seed trains every design once; use a sweep for more"),
        default=10,
        help=f"number of seeds, 0..K-1 (default 10, at most {MAX_SEEDS})",
    )
    p.add_argument("--seed-start", type=int, default=0, help="first seed (default 0)")
    p.add_argument(
        "--jobs",
        type=bounded_int(1, MAX_JOBS, "worker processes"),
        default=None,
        help="worker processes (default: one per core)",
    )
    p.add_argument(
        "--methods",
        nargs="+",
        default=list(METHODS),
        choices=METHODS,
        metavar="NAME",
        help=f"reward designs to run (default: all of {' '.join(METHODS)})",
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        help="config TOML: the SGR config and, in [experiment], the readings (label, "
        "collision, probe, map) (default: the packaged configs/paper.toml)",
    )
    p.add_argument(
        "--map",
        default=None,
        metavar="NAME|FILE",
        help=f"map: one of {', '.join(MAP_NAMES)} or a map file (default: the config's "
        "[experiment] map, else paper, the reconstruction of Fig. 2)",
    )
    p.add_argument(
        "--probes", type=int, default=20, help="probes per branch action and seed (default 20)"
    )
    p.add_argument(
        "--out", type=Path, default=Path("results"), help="output folder (default: results/)"
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="fast",
        help="SGR evaluator: fast (compiled, default) or reference (plain per-input loop)",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=reproduce)


def reproduce(args: argparse.Namespace) -> int:
    """Run the experiment described by parsed arguments; returns the exit status."""
    config, readings = experiment_config(args.config)
    if args.map is not None:
        readings = dataclasses.replace(readings, map=args.map)
    settings = ExperimentSettings(
        trials=args.trials,
        seeds=tuple(range(args.seed_start, args.seed_start + args.seeds)),
        methods=tuple(dict.fromkeys(args.methods)),
        probes=args.probes,
        engine=args.engine,
        readings=readings,
    )
    grid = resolve_map(readings.map)
    jobs = default_jobs() if args.jobs is None else max(1, args.jobs)
    with output_folder(args.out):  # checked before any work; removed if left empty
        start = time.perf_counter()
        result = run_experiment(
            settings, config, grid, jobs=jobs, progress=not args.no_progress and None
        )
        wall = time.perf_counter() - start
        peak_mb = peak_rss_mb()
        extra = {
            "wall_time_s": round(wall, 2),
            "jobs": jobs,
            "engine": args.engine,
            "peak_rss_mb": None if peak_mb is None else round(peak_mb, 1),
        }
        summary = write_reproduction(result, args.out, extra)
    _print_overview(summary, args.out, wall)
    return 0


def peak_rss_mb() -> float | None:
    """Peak resident memory of this process and its finished workers, in MB (POSIX only).

    Returns:
        The larger of the two, or None where the platform has no ``resource`` module.
    """
    try:
        import resource
    except ImportError:  # Windows
        return None
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(own, children) / 1024.0


def _print_overview(summary: dict[str, Any], out: Path, wall: float) -> None:
    lines = [f"wrote {out}/ in {wall:.1f} s:"]
    for name, s in summary["methods"].items():
        ranks = ", ".join(f"{k}: {'yes' if v else 'no'}" for k, v in s["rankings"].items())
        lines.append(
            f"  {name:8s} ideal path {s['ideal_path_fraction']:.0%} of seeds, goal "
            f"{s['reached_goal_fraction']:.0%}, last-100 mean "
            f"{s['final_actions_mean']:.1f} actions; {ranks}"
        )
    fid = summary["fidelity"]
    if fid.get("score") is not None:
        lines.append(
            f"  fidelity to Tables 5-7: score {fid['score']:.4f} (lower is closer; PropSGR "
            f"reward MAE {fid['reward_mae']['PropSGR']:.4f}, PrevSGR "
            f"{fid['reward_mae']['PrevSGR']:.4f})"
        )
    for key, r in fid.get("results", {}).items():
        ours = "n/a" if r["holds"] is None else ("yes" if r["holds"] else "no")
        lines.append(
            f"  {key} {r['result']}: paper: yes, ours: {ours} "
            f"({r['seeds_holding']} of {r['seeds']} seeds)"
        )
    lines.append(f"  see {out / 'tables.md'} and the figures beside it")
    print("\n".join(lines))
    sys.stdout.flush()
