"""Write a reproduction's results: summary.json, tables.md, CSVs, figures, resolved config.

Every file is first written under a temporary name in the output folder and renamed into
place only when all are complete, ``summary.json`` last (:class:`sgreward._io.TempFiles`),
so an interrupted run leaves no partial result behind. ``summary.json`` holds no timing,
so the same seeds give a byte-identical file.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from sgreward._io import TempFiles
from sgreward.config import dump_config
from sgreward.envs.maps import parse_branch_label
from sgreward.experiment._paper import PAPER_EVALUATIONS, PAPER_REWARDS, manual2_noise_free
from sgreward.experiment.fidelity import SGR_METHODS, branch_tables, fidelity, seed_record
from sgreward.experiment.probes import branch_transition
from sgreward.experiment.runner import ExperimentResult
from sgreward.experiment.settings import readings_toml

__all__ = ["summarize", "write_reproduction"]

RANKINGS = (("((5,b),down)", "((3,b),up)"), ("((3,f),up)", "((5,f),down)"))


def _r(x: float | np.floating[Any]) -> float:
    return round(float(x), 8)


def _method_summary(
    result: ExperimentResult, method: str, tables: dict[str, Any]
) -> dict[str, Any]:
    runs = result.by_method(method)
    grid = result.grid
    branch = tables[method]["rewards"]
    actions = np.stack([r.actions for r in runs]).astype(float)
    final = float(actions[:, -min(100, actions.shape[1]) :].mean())
    lengths = [len(r.greedy_path) - 1 for r in runs if r.reached_goal]
    path_len = float(np.mean(lengths)) if lengths else math.nan
    pairs = [(a, b) for a, b in RANKINGS if a in branch and b in branch]
    rankings = {f"{a} over {b}": bool(branch[a]["mean"] > branch[b]["mean"]) for a, b in pairs}
    rankings_median = {
        f"{a} over {b}": bool(branch[a]["median"] > branch[b]["median"]) for a, b in pairs
    }
    out: dict[str, Any] = {
        "branch_rewards": branch,
        "rankings": rankings,
        "rankings_by_median": rankings_median,
        "ideal_path_fraction": _r(np.mean([r.ideal for r in runs])),
        "reached_goal_fraction": _r(np.mean([r.reached_goal for r in runs])),
        "greedy_paths": {str(r.seed): r.greedy_path for r in runs},
        "greedy_path_length_mean": None if math.isnan(path_len) else _r(path_len),
        "final_actions_mean": _r(final),
        "converged": bool(lengths) and abs(final - path_len) <= 0.1 * path_len,
        "actions_per_trial_mean": [_r(v) for v in actions.mean(axis=0)],
        "per_seed": {str(r.seed): seed_record(r, result.settings.readings) for r in runs},
    }
    if method in SGR_METHODS:
        out["sensor_evaluations"] = tables[method]["evaluations"]
    if method == "Manual2":
        label_reading = result.settings.readings.label
        out["noise_free_branch_rewards"] = {
            label: _r(manual2_noise_free(**_terrain(grid, label, label_reading)))
            for label in branch
        }
    return out


def _terrain(grid: Any, label: str, reading: str) -> dict[str, bool]:
    """The terrain of the square a branch action enters."""
    transition = branch_transition(grid, label, reading)
    t = grid.terrain(transition[1] if transition else parse_branch_label(label)[0])
    return {"uneven": bool(t["uneven"]), "hot": bool(t["hot"])}


def summarize(result: ExperimentResult) -> dict[str, Any]:
    """The content of ``summary.json``."""
    cfg = result.config
    settings = result.settings.as_dict()
    settings["map"] = result.grid.name
    settings["sgr"] = {
        "gamma_e": cfg.gamma_e,
        "rho": cfg.logarithmic.rho,
        "x": [
            cfg.weighted_average.x1,
            cfg.weighted_average.x2,
            cfg.weighted_average.x3,
            cfg.weighted_average.x4,
        ],
        "predictors": {s.name: vars(s.predictor) for s in cfg.sensors},
        "units": ",".join(sorted({s.predictor.units for s in cfg.sensors})),
    }
    tables = branch_tables(result, result.settings.readings)
    methods = {m: _method_summary(result, m, tables) for m in result.settings.methods}
    return {
        "settings": settings,
        "seeds": list(result.settings.seeds),
        "methods": methods,
        "fidelity": fidelity(tables, methods, list(result.settings.seeds)),
        "paper": {"rewards": PAPER_REWARDS, "evaluations": PAPER_EVALUATIONS},
    }


def _fmt(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.6f}"


def tables_markdown(summary: dict[str, Any]) -> str:
    """Tables 4-7 with our values (mean ± std over seeds and probes) beside the paper's."""
    methods = summary["methods"]
    lines = ["# Reproduction of Tables 4-7", ""]
    seeds = summary["seeds"]
    readings = summary["settings"]["readings"]
    lines.append(
        f"{len(seeds)} seeds, {summary['settings']['trials']} trials, "
        f"{summary['settings']['probes']} measurements per branch action and seed. "
        "Ours: mean ± std (median) over all of them. Readings: "
        + ", ".join(f"{k} = {v}" for k, v in readings.items())
        + f", units = {summary['settings']['sgr']['units']}, "
        f"gamma_e = {summary['settings']['sgr']['gamma_e']}."
    )
    for title, group in (
        ("Table 4 (manual rewards)", ("Manual1", "Manual2")),
        ("Table 5 (SGR rewards)", SGR_METHODS),
    ):
        present = [m for m in group if m in methods]
        if not present:
            continue
        lines += [
            "",
            f"## {title}",
            "",
            "| (coordinate, action) | "
            + " | ".join(f"{m} ours | {m} paper" for m in present)
            + " |",
        ]
        lines.append("|---" * (1 + 2 * len(present)) + "|")
        for label in summary["settings"]["branches"]:
            cells = []
            for m in present:
                b = methods[m]["branch_rewards"].get(label)
                cells.append(
                    "n/a"
                    if b is None
                    else f"{b['mean']:.6f} ± {b['std']:.6f} (median {b['median']:.6f})"
                )
                cells.append(_fmt(PAPER_REWARDS[m].get(label)))
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    for number, m in (("6", "PrevSGR"), ("7", "PropSGR")):
        if m not in methods:
            continue
        lines += ["", f"## Table {number} ({m} sensor evaluations M_E, ours / paper)", ""]
        lines.append("| (coordinate, action) | vib. | temp. | coll. |")
        lines.append("|---|---|---|---|")
        for label, ev in methods[m]["sensor_evaluations"].items():
            paper = PAPER_EVALUATIONS[m].get(label, (None, None, None))
            ours = list(ev.values())
            cells = [f"{o:.6f} / {_fmt(p)}" for o, p in zip(ours, paper, strict=False)]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += _fidelity_markdown(summary.get("fidelity"))
    lines += ["", "## Learned paths and convergence (Figs. 3-4)", ""]
    lines.append(
        "| design | ideal path | reached goal | greedy length | "
        "mean actions, last 100 trials | converged | rankings |"
    )
    lines.append("|---|---|---|---|---|---|---|")
    for m, s in methods.items():
        rank = ", ".join(f"{k}: {'yes' if v else 'no'}" for k, v in s["rankings"].items())
        length = s["greedy_path_length_mean"]
        lines.append(
            f"| {m} | {s['ideal_path_fraction']:.0%} | {s['reached_goal_fraction']:.0%} | "
            f"{'n/a' if length is None else f'{length:.1f}'} | {s['final_actions_mean']:.1f} | "
            f"{'yes' if s['converged'] else 'no'} | {rank} |"
        )
    return "\n".join(lines) + "\n"


def _fidelity_markdown(fid: dict[str, Any] | None) -> list[str]:
    """The fidelity score under the tables (see :mod:`sgreward.experiment.fidelity`)."""
    if not fid:
        return []

    def num(x: float | None) -> str:
        return "n/a" if x is None else f"{x:.4f}"

    lines = ["", "## Fidelity to the paper (lower is closer)", ""]
    lines.append("| score | PrevSGR | PropSGR |")
    lines.append("|---|---|---|")
    for key, title in (
        ("reward_mae", "reward MAE (Table 5)"),
        ("evaluation_mae", "M_E MAE (Tables 6-7)"),
    ):
        row = fid[key]
        lines.append(f"| {title} | {num(row.get('PrevSGR'))} | {num(row.get('PropSGR'))} |")
    lines.append("")
    extra = [f"score {num(fid.get('score'))}"]
    if "manual2_mae" in fid:
        extra.append(f"Manual2 MAE (Table 4) {num(fid['manual2_mae'])}")
    if "table4_exact" in fid:
        extra.append(f"Table 4 Manual1 exact: {'yes' if fid['table4_exact'] else 'no'}")
    lines.append("; ".join(extra) + ".")
    claims = ", ".join(
        f"{k}: {'n/a' if v is None else ('yes' if v else 'no')}" for k, v in fid["claims"].items()
    )
    lines += ["", f"Claims of earlier versions: {claims}."]
    if "results" in fid:
        lines += ["", "## The results of section 4.4", ""]
        lines += ["| | result | paper | ours | seeds |", "|---|---|---|---|---|"]
        for key, r in fid["results"].items():
            ours = "n/a" if r["holds"] is None else ("yes" if r["holds"] else "no")
            lines.append(
                f"| {key} | {r['result']} | yes | {ours} | {r['seeds_holding']} of {r['seeds']} |"
            )
    return lines


def _write_csvs(result: ExperimentResult, files: TempFiles) -> None:
    _, fh = files.new("actions_per_trial.csv")
    with fh:
        w = csv.writer(fh)
        w.writerow(["method", "seed", "trial", "actions", "return"])
        for run in result.runs:
            for t, (a, g) in enumerate(zip(run.actions, run.returns, strict=True)):
                w.writerow([run.method, run.seed, t, int(a), f"{g:.8f}"])
    _, fh = files.new("probes.csv")
    with fh:
        w = csv.writer(fh)
        names = next((r.sensor_names for r in result.runs if r.method in SGR_METHODS), ())
        head = ["method", "seed", "reading", "label", "probe", "reward"]
        w.writerow([*head, *(f"M_E_{n}" for n in names)])
        for run in result.runs:
            for reading, by_label in run.probes.items():
                for label, probe in by_label.items():
                    for k, reward in enumerate(probe.rewards):
                        ev = (
                            []
                            if probe.evaluations is None
                            else [f"{v:.8f}" for v in probe.evaluations[k]]
                        )
                        row = [run.method, run.seed, reading, label, k, f"{reward:.8f}", *ev]
                        w.writerow(row)


def write_reproduction(
    result: ExperimentResult, out: Path, extra: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Write every result file into ``out`` atomically; returns the summary.

    Args:
        result: The experiment.
        out: The output folder (created if needed).
        extra: Run facts that vary between runs (wall time, jobs), written to ``run.json``.
    """
    from sgreward.experiment._plots import plot_actions, plot_paths

    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(result)
    files = TempFiles(out)
    texts = {
        "tables.md": tables_markdown(summary),
        "config.toml": dump_config(result.config) + "\n" + readings_toml(result.settings.readings),
        "map.txt": result.grid.render() + "\n",
        "run.json": json.dumps(extra or {}, indent=1) + "\n",
    }
    try:
        for name, text in texts.items():
            _, fh = files.new(name)
            with fh:
                fh.write(text)
        _write_csvs(result, files)
        for name, plot in (("actions_per_trial.png", plot_actions), ("paths.png", plot_paths)):
            path, fh = files.new(name)
            fh.close()
            plot(summary, result, path)
        _, fh = files.new("summary.json")  # created last, so renamed into place last
        with fh:
            fh.write(json.dumps(summary, indent=1, sort_keys=False) + "\n")
        files.commit()
    except BaseException:
        files.discard()
        raise
    return summary
