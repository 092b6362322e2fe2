"""A sweep's results: ``results.csv`` (tidy), ``sweep.md`` (per cell) and a plot per field.

``results.csv`` has one row per cell x seed x design: the cell's index and label, one
column per varied field, the seed and design, that seed's summary metrics (``ideal``,
``reached_goal``, ``final_actions_mean``, ``greedy_path_length``, the branch rewards'
medians and the two rankings of Table 5) and that seed's fidelity to the paper (the
design's ``reward_mae`` and ``evaluation_mae``, the seed's ``score`` and, as 1 or 0, whether
each of the eight results ``R1``-``R8`` holds in that seed, empty where a design it needs
was not run; :mod:`sgreward.experiment.fidelity`). ``sweep.md`` gives per cell and design
the mean and 95% interval over seeds, and per cell the fidelity of all its seeds pooled
(exactly what ``sgreward reproduce`` reports for those seeds, with the seeds in which each
of the paper's eight results holds).
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from sgreward._io import TempFiles
from sgreward.experiment.fidelity import rank_key, seeds_needed
from sgreward.experiment.report import RANKINGS, summarize
from sgreward.sweep.run import SweepResult

__all__ = ["cell_summaries", "result_rows", "write_sweep"]

_METRICS = ("ideal", "reached_goal", "final_actions_mean", "greedy_path_length")
_RANK_NAMES = tuple(f"{a} over {b}" for a, b in RANKINGS)


def _value(v: Any) -> Any:
    if isinstance(v, list | tuple):
        return "+".join(map(str, v))
    return v


def result_rows(result: SweepResult) -> list[dict[str, Any]]:
    """The rows of ``results.csv``, in cell, seed, design order."""
    fields = list(result.spec.fields)
    rows = []
    for cell in result.spec.cells:
        for seed in result.spec.seeds:
            summary = summarize(result.experiment(cell, (seed,)))
            fid = summary["fidelity"]
            for method, s in summary["methods"].items():
                row: dict[str, Any] = {"cell": cell.index, "label": cell.label}
                row.update({f: _value(cell.values.get(f, "")) for f in fields})
                row.update(
                    {
                        "seed": seed,
                        "method": method,
                        "ideal": int(s["ideal_path_fraction"] == 1.0),
                        "reached_goal": int(s["reached_goal_fraction"] == 1.0),
                        "final_actions_mean": s["final_actions_mean"],
                        "greedy_path_length": s["greedy_path_length_mean"],
                    }
                )
                for label in cell.settings.branches:
                    stats_ = s["branch_rewards"].get(label)
                    row[f"reward {label}"] = None if stats_ is None else stats_["median"]
                for name in _RANK_NAMES:
                    holds = s["rankings"].get(name)
                    row[name] = None if holds is None else int(holds)
                row["reward_mae"] = fid["reward_mae"].get(method)
                row["evaluation_mae"] = fid["evaluation_mae"].get(method)
                row["score"] = fid["score"]
                for key, found in fid["results"].items():  # this seed: 1, 0, or None
                    row[key] = None if found["holds"] is None else found["seeds_holding"]
                rows.append(row)
    return rows


def _csv(rows: list[dict[str, Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if v is None else v for k, v in row.items()})
    return buffer.getvalue()


def _interval(values: list[float]) -> tuple[float, float]:
    """Mean and half-width of the 95% t-interval (0 for one value)."""
    x = np.asarray([v for v in values if v is not None and not math.isnan(v)], dtype=float)
    if x.size == 0:
        return math.nan, math.nan
    if x.size == 1:
        return float(x[0]), 0.0
    half = stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size)
    return float(x.mean()), float(half)


def cell_summaries(result: SweepResult) -> list[dict[str, Any]]:
    """Per cell: the pooled ``fidelity`` of all its seeds (as ``reproduce`` reports it)."""
    out = []
    for cell in result.spec.cells:
        summary = summarize(result.experiment(cell))
        out.append({"cell": cell, "fidelity": summary["fidelity"], "methods": summary["methods"]})
    return out


def _fmt(v: Any, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _markdown(result: SweepResult, rows: list[dict[str, Any]], cells: list[dict[str, Any]]) -> str:
    spec = result.spec
    n = len(spec.seeds)
    lines = [
        f"# Sweep {spec.source or ''}".rstrip(),
        "",
        f"{len(spec.cells)} cells x {n} seeds ({spec.mode}); {result.total} tasks, "
        f"{result.ran} run by the last call. Fidelity: lower is closer to the paper's Tables "
        "5-7 (the mean of the four MAEs; `sgreward.experiment.fidelity`), all seeds pooled.",
        "",
        "## Fidelity per cell",
        "",
        f"R1-R8: the seeds of {n} in which each of the paper's eight results holds "
        "(`sgreward.experiment.fidelity.RESULTS`); a result holds in a cell where it holds "
        f"in at least {seeds_needed(n)} of them.",
        "",
        "| cell | score | reward MAE Prev / Prop | M_E MAE Prev / Prop | R1-R8 | results held |",
        "|---|---|---|---|---|---|",
    ]
    for entry in cells:
        fid, cell = entry["fidelity"], entry["cell"]
        rm, em = fid["reward_mae"], fid["evaluation_mae"]
        counts = " ".join(
            "n/a" if r["holds"] is None else str(r["seeds_holding"])
            for r in fid["results"].values()
        )
        lines.append(
            f"| {cell.label} | {_fmt(fid['score'])} | {_fmt(rm.get('PrevSGR'))} / "
            f"{_fmt(rm.get('PropSGR'))} | {_fmt(em.get('PrevSGR'))} / {_fmt(em.get('PropSGR'))} "
            f"| {counts} | {fid['results_held']} |"
        )
    scored = [e for e in cells if e["fidelity"]["score"] is not None]
    if scored:
        best = min(scored, key=lambda e: e["fidelity"]["score"])
        first = min(scored, key=lambda e: rank_key(e["fidelity"]["results_held"],
                                                   e["fidelity"]["score"]))  # fmt: skip
        lines += [
            "",
            f"Closest to the paper: **{best['cell'].label}** "
            f"(score {best['fidelity']['score']:.4f}).",
            "",
            f"First by the default's rule (the most results held, then the score): "
            f"**{first['cell'].label}** ({first['fidelity']['results_held']} of 8, "
            f"score {first['fidelity']['score']:.4f}).",
        ]
    lines += [
        "",
        f"## Per design (seeds of {n} with the property; last-100 actions: mean and 95% "
        "interval over seeds)",
        "",
        "| cell | design | ideal path | reaches goal | last-100 actions | "
        + " | ".join(_RANK_NAMES)
        + " |",
        "|---|---|---|---|---|" + "---|" * len(_RANK_NAMES),
    ]
    for cell in spec.cells:
        for method in cell.settings.methods:
            mine = [r for r in rows if r["cell"] == cell.index and r["method"] == method]
            cols = []
            for key in ("ideal", "reached_goal", "final_actions_mean", *_RANK_NAMES):
                values = [r[key] for r in mine if r[key] is not None]
                if not values:
                    cols.append("n/a")
                elif key == "final_actions_mean":
                    mean, half = _interval(values)
                    cols.append(f"{mean:.1f} ± {half:.1f}")
                else:  # a yes/no per seed: how many seeds
                    cols.append(f"{int(sum(values))}/{len(values)}")
            lines.append(f"| {cell.label} | {method} | " + " | ".join(cols) + " |")
    return "\n".join(lines) + "\n"


def _numeric(values: tuple[Any, ...]) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def _plot_field(result: SweepResult, rows: list[dict[str, Any]], field: str, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    values = result.spec.fields[field]
    numeric = _numeric(values)
    xs = list(values) if numeric else list(range(len(values)))
    fig = Figure(figsize=(9, 3.6))
    FigureCanvasAgg(fig)
    ax_score, ax_actions = fig.subplots(1, 2)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    for method in methods:
        means, halves = [], []
        for v in values:
            mine = [
                r["final_actions_mean"]
                for r in rows
                if r["method"] == method and r[field] == _value(v)
            ]
            mean, half = _interval(mine)
            means.append(mean)
            halves.append(half)
        ax_actions.errorbar(xs, means, yerr=halves, marker="o", capsize=3, label=method)
    score_means, score_halves = [], []
    for v in values:
        seen = {(r["cell"], r["seed"]): r["score"] for r in rows if r[field] == _value(v)}
        mean, half = _interval(list(seen.values()))
        score_means.append(mean)
        score_halves.append(half)
    ax_score.errorbar(xs, score_means, yerr=score_halves, marker="o", capsize=3, color="k")
    for ax in (ax_score, ax_actions):
        ax.set_xlabel(field)
        if not numeric:
            ax.set_xticks(xs, [_value(v) for v in values])
        elif len(values) > 2 and min(values) > 0 and max(values) / min(values) >= 20:
            ax.set_xscale("log")
        ax.grid(alpha=0.3)
    ax_score.set_ylabel("fidelity score per seed (lower: closer)")
    ax_actions.set_ylabel("mean actions, last 100 trials")
    ax_actions.legend(fontsize=8)
    fig.suptitle(f"{field}: mean and 95% interval over seeds (and other fields' cells)")
    fig.tight_layout()
    fig.savefig(path, format="png", dpi=110)


def write_sweep(result: SweepResult, out: str | Path, plots: bool = True) -> list[dict[str, Any]]:
    """Write ``results.csv``, ``sweep.md`` and ``<field>.png`` into ``out`` atomically.

    Returns:
        The rows of ``results.csv``.
    """
    out = Path(out)
    rows = result_rows(result)
    cells = cell_summaries(result)
    files = TempFiles(out)
    try:
        texts = {"results.csv": _csv(rows), "sweep.md": _markdown(result, rows, cells)}
        for name, text in texts.items():
            _, fh = files.new(name)
            with fh:
                fh.write(text)
        if plots:
            for field in result.spec.fields:
                safe = "".join(c if c.isalnum() or c in "._-" else "_" for c in field)
                path, fh = files.new(f"{safe}.png")
                fh.close()
                _plot_field(result, rows, field, path)
        files.commit()
    except BaseException:
        files.discard()
        raise
    return rows
