"""Figures 3 and 4 of the paper, regenerated over seeds.

The figures are drawn on their own Agg canvases (:class:`matplotlib.figure.Figure`), so
importing or calling this module never changes matplotlib's global backend or state.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle
from scipy import stats

from sgreward.envs.maps import column_letters, parse_square
from sgreward.experiment.runner import ExperimentResult

__all__ = ["plot_actions", "plot_paths"]

COLORS = {"Manual1": "#1f77b4", "Manual2": "#2ca02c", "PrevSGR": "#d62728", "PropSGR": "#9467bd"}


def plot_actions(summary: dict[str, Any], result: ExperimentResult, path: Path) -> None:
    """Fig. 3: actions per trial, mean over seeds with a 95% t-interval band, log scale.

    The band is the t-interval of the mean, clipped to the range of the seeds' values.
    """
    fig = Figure(figsize=(11, 5), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for method in result.settings.methods:
        runs = result.by_method(method)
        actions = np.stack([r.actions for r in runs]).astype(float)
        mean = actions.mean(axis=0)
        trials = np.arange(1, actions.shape[1] + 1)
        color = COLORS.get(method)
        ax.plot(trials, mean, color=color, lw=1.4, label=f"{method} ({len(runs)} seeds)")
        if actions.shape[0] > 1:
            sem = actions.std(axis=0, ddof=1) / np.sqrt(actions.shape[0])
            half = stats.t.ppf(0.975, actions.shape[0] - 1) * sem
            # A t-interval can leave the range of the data when seeds disagree (16 vs 200
            # actions); the mean cannot, so the band is clipped to the seeds' range.
            low = np.maximum(mean - half, actions.min(axis=0))
            high = np.minimum(mean + half, actions.max(axis=0))
            ax.fill_between(trials, low, high, color=color, alpha=0.2, lw=0)
    ideal = len(result.grid.ideal_path()) - 1
    ax.axhline(ideal, color="black", ls="--", lw=0.8, label=f"ideal path ({ideal} moves)")
    ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel("actions per trial (log scale)")
    ax.set_title(
        "Actions per trial (paper Fig. 3): mean over seeds, "
        "95% t-interval (within the seeds' range)"
    )
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, borderaxespad=0)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()  # the legend stands right of the axes, off the data
    fig.savefig(path, format="png")


def _draw_map(ax: Any, result: ExperimentResult) -> None:
    grid = result.grid
    for r in range(grid.n_rows):
        for c in range(grid.n_cols):
            pos = (r, c)
            if grid.is_wall(pos):
                color = "#444444"
            else:
                t = grid.terrain(pos)
                color = {
                    (True, True): "#e6a0c4",
                    (True, False): "#d9b38c",
                    (False, True): "#f4a582",
                    (False, False): "#f7f7f7",
                }[(bool(t["uneven"]), bool(t["hot"]))]
            ax.add_patch(Rectangle((c, r), 1, 1, facecolor=color, edgecolor="#bbbbbb", lw=0.5))
    for label, pos in (("S", grid.start), ("G", grid.goal)):  # above the paths, always legible
        ax.text(
            pos[1] + 0.5,
            pos[0] + 0.5,
            label,
            ha="center",
            va="center",
            weight="bold",
            zorder=10,
            bbox={"boxstyle": "circle,pad=0.2", "facecolor": "white", "edgecolor": "black"},
        )
    ax.set_xlim(0, grid.n_cols)
    ax.set_ylim(grid.n_rows, 0)
    ax.set_xticks(np.arange(grid.n_cols) + 0.5, [column_letters(c) for c in range(grid.n_cols)])
    ax.set_yticks(np.arange(grid.n_rows) + 0.5, [str(r + 1) for r in range(grid.n_rows)])
    ax.set_aspect("equal")


def plot_paths(summary: dict[str, Any], result: ExperimentResult, path: Path) -> None:
    """Fig. 4: each design's greedy paths after learning, drawn over the map."""
    methods = list(result.settings.methods)
    cols = min(2, len(methods))
    rows = (len(methods) + cols - 1) // cols
    fig = Figure(figsize=(5.2 * cols, 4.4 * rows), dpi=120)
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False)
    ideal = result.grid.ideal_path()
    for ax, method in zip(axes.flat, methods, strict=False):
        _draw_map(ax, result)
        ax.plot(
            [c + 0.5 for _, c in ideal], [r + 0.5 for r, _ in ideal], color="black", ls=":", lw=1.2
        )
        runs = result.by_method(method)
        counts: dict[tuple[str, ...], int] = {}
        for run in runs:
            counts[tuple(run.greedy_path)] = counts.get(tuple(run.greedy_path), 0) + 1
        for k, (squares, n) in enumerate(sorted(counts.items(), key=lambda kv: -kv[1])):
            pts = [parse_square(s) for s in squares]
            jitter = 0.08 * (k - (len(counts) - 1) / 2)
            ax.plot(
                [c + 0.5 + jitter for _, c in pts],
                [r + 0.5 + jitter for r, _ in pts],
                color=COLORS.get(method),
                lw=1.0 + 3.0 * n / len(runs),
                alpha=0.85,
                marker="o",
                ms=2.5,
            )
            if squares[-1] != squares[0] and pts[-1] == result.grid.goal:
                continue
            end = pts[-1]  # the greedy path stops short of the goal: mark where and how often
            ax.plot(
                end[1] + 0.5, end[0] + 0.5, marker="X", ms=12, color=COLORS.get(method), mec="black"
            )
            ax.annotate(
                f"stuck at {squares[-1]} ({n}/{len(runs)} seeds)",
                (end[1] + 0.5, end[0] + 0.5),
                xytext=(6, -14 - 12 * k),
                textcoords="offset points",
                fontsize=8,
                color="black",
            )
        s = summary["methods"][method]
        ax.set_title(
            f"{method}: ideal {s['ideal_path_fraction']:.0%}, "
            f"goal {s['reached_goal_fraction']:.0%} of seeds",
            fontsize=10,
        )
    for ax in list(axes.flat)[len(methods) :]:
        ax.axis("off")
    legend = [
        Patch(color="#d9b38c", label="uneven"),
        Patch(color="#f4a582", label="hot"),
        Patch(color="#e6a0c4", label="uneven + hot"),
        Patch(color="#444444", label="wall"),
    ]
    fig.legend(handles=legend, loc="lower center", ncol=4, fontsize=9)
    fig.suptitle(
        "Greedy paths after learning (paper Fig. 4); dotted: ideal path; width: share of seeds"
    )
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    fig.subplots_adjust(hspace=0.28)  # keep a row's column letters clear of the next title
    fig.savefig(path, format="png")
