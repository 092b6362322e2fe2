"""The results of a sensor-log replay as files and a plot (``sgreward evaluate``).

:func:`write_replay` writes ``actions.csv`` (one row per action),
``evaluations.png`` (every sensor's ``M_E`` and the reward over the log), ``config.toml``
(the resolved config) and ``summary.json`` into ``--out``; every file is written to a
temporary file in the same directory and renamed into place only when the whole log has
been evaluated, so an error leaves no partial result. The reading itself is
:mod:`sgreward.replay.log`; the command line is :mod:`sgreward.cli._evaluate`.
"""

from __future__ import annotations

import csv
import json
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sgreward._io import TempFiles, check_writable
from sgreward._types import FloatArray
from sgreward.config import SGRConfig, dump_config
from sgreward.engines import SGRGenerator
from sgreward.errors import SensorInputError
from sgreward.replay import LogReplay

__all__ = ["write_replay"]


#: Most points a plot series keeps; longer logs are averaged into buckets.
PLOT_POINTS = 2000


# ---------------------------------------------------------------------- results
class _Downsampler:
    """Constant-memory series for plotting: bucket means, minima and maxima.

    Buckets hold ``width`` consecutive points; when ``capacity`` buckets are full,
    neighbours are merged pairwise and ``width`` doubles, so at most ``capacity``
    buckets are ever kept whatever the number of points.
    """

    def __init__(self, n_series: int, capacity: int = PLOT_POINTS):
        self.capacity = capacity + capacity % 2
        self.width = 1
        self.full = 0
        self.points = 0
        shape = (self.capacity, n_series)
        self.count = np.zeros(self.capacity, dtype=np.int64)
        self.x = np.zeros(self.capacity)
        self.sum = np.zeros(shape)
        self.lo = np.full(shape, np.inf)
        self.hi = np.full(shape, -np.inf)

    def add(self, x: float, values: FloatArray) -> None:
        b = self.full
        self.count[b] += 1
        self.x[b] += x
        self.sum[b] += values
        np.minimum(self.lo[b], values, out=self.lo[b])
        np.maximum(self.hi[b], values, out=self.hi[b])
        self.points += 1
        if self.count[b] == self.width:
            self.full += 1
            if self.full == self.capacity:
                self._halve()

    def _halve(self) -> None:
        half = self.capacity // 2
        self.count[:half] = self.count[0::2] + self.count[1::2]
        self.x[:half] = self.x[0::2] + self.x[1::2]
        self.sum[:half] = self.sum[0::2] + self.sum[1::2]
        self.lo[:half] = np.minimum(self.lo[0::2], self.lo[1::2])
        self.hi[:half] = np.maximum(self.hi[0::2], self.hi[1::2])
        self.count[half:] = 0
        self.x[half:] = 0.0
        self.sum[half:] = 0.0
        self.lo[half:] = np.inf
        self.hi[half:] = -np.inf
        self.full = half
        self.width *= 2

    def series(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(x, mean, min, max)``: x of shape (k,), the others (k, n_series)."""
        k = self.full + (1 if self.count[self.full] else 0)
        c = self.count[:k].astype(np.float64)
        return self.x[:k] / c, self.sum[:k] / c[:, None], self.lo[:k], self.hi[:k]


def _plot(
    path: Path,
    samples: _Downsampler,
    names: Sequence[str],
    title: str,
    xlabel: str,
) -> None:
    """Draw the reward and every sensor's ``M_E`` (Agg canvas, no global backend change)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    x, mean, lo, hi = samples.series()
    n = len(names) + 1
    fig = Figure(figsize=(11, 1.3 + 1.9 * n), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    labels = ["reward M*", *(f"M_E {name}" for name in names)]
    colors = ["C3", *(f"C{k}" for k in range(10) if k != 3)]
    for j, ax in enumerate(axes):
        color = colors[j % len(colors)]
        if samples.width > 1:
            ax.fill_between(x, lo[:, j], hi[:, j], color=color, alpha=0.25, linewidth=0)
        ax.plot(x, mean[:, j], color=color, linewidth=0.9)
        ax.set_ylabel(labels[j])
        ax.grid(True, alpha=0.3)
        if j == 0:
            ax.axhline(0.0, color="0.4", linewidth=0.7, linestyle="--")
        else:
            ax.axhline(0.5, color="0.4", linewidth=0.7, linestyle="--")
            ax.set_ylim(-0.03, 1.03)
    axes[-1].set_xlabel(xlabel)
    note = (
        f" (each point: mean of {samples.width} actions; band: min to max)"
        if samples.width > 1
        else ""
    )
    axes[0].set_title(title + note, fontsize=10)
    fig.savefig(path, format="png", dpi=100)


def _integration_name(generator: SGRGenerator) -> str | None:
    integration = getattr(generator, "integration", None)
    name = getattr(integration, "name", integration)
    return name if isinstance(name, str) else None


def write_replay(
    replay: LogReplay,
    out: str | os.PathLike[str],
    config: SGRConfig,
    plot: bool = True,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Run a replay to the end and write its results atomically into ``out``.

    Writes ``actions.csv`` (``index, first_line, last_line, n_inputs`` [, ``action``]
    [, ``t_start, t_end``], ``reward``, ``M_E_<sensor>``..., ``active_<sensor>``... as 0/1,
    ``warming_up`` (some sensor warms up, :func:`~sgreward.replay.log.warming_up`) and
    ``alarm`` (a sensor that does not warm up indicates danger), both 0/1, and with
    ``replay.explain`` ``why``: the indicators of each dangerous sensor below 0.5),
    ``evaluations.png`` (unless ``plot`` is false), ``config.toml`` and ``summary.json``.
    Nothing is renamed into place unless the whole log was evaluated.

    Args:
        replay: From :func:`evaluate_log`, not yet iterated.
        out: The output directory (created if needed).
        config: The resolved config, written as ``config.toml``.
        plot: Draw ``evaluations.png``.
        progress: Show a tqdm bar of rows on stderr (``None``: only on a terminal).

    Returns:
        The summary (also ``summary.json``): rows, actions, skipped rows, alarms (warm-up
        actions never count), warm-up actions, seconds, rows/s, and what the source adds
        (:meth:`~sgreward.replay.log.LogReplay.source_summary`).

    Raises:
        ConfigError: If ``out`` cannot be written.
        SensorInputError: As :func:`evaluate_log`; no result file is left behind.
    """
    from tqdm import tqdm

    out_dir = Path(out)
    check_writable(out_dir)
    names = replay.generator.sensor_names
    files = TempFiles(out_dir)
    samples = _Downsampler(len(names) + 1)
    start = time.perf_counter()
    bar = tqdm(
        desc=f"evaluate {replay.path.name}",
        unit=" rows",
        unit_scale=True,
        disable=None if progress is None else not progress,
        file=sys.stderr,
        mininterval=0.5,
    )
    try:
        _, f = files.new("actions.csv")
        with f:
            counts = _write_actions(replay, csv.writer(f, lineterminator="\n"), samples, bar)
        bar.close()
        if replay.actions == 0:
            detail = f" ({replay.skipped} bad rows skipped)" if replay.skipped else ""
            raise SensorInputError(f"{replay.path}: no data rows to evaluate{detail}")
        seconds = time.perf_counter() - start
        if plot:
            tmp, f = files.new("evaluations.png")
            f.close()
            title = (
                f"SGR evaluation of {replay.path.name}: {replay.actions} actions, "
                f"{replay.rows} rows"
            )
            xlabel = "action" if replay.time_column is None else f"{replay.time_column} (start)"
            if counts.origin is not None:
                xlabel = (
                    f"seconds from the first input (start of each action; t0 = {counts.origin!r})"
                )
            _plot(tmp, samples, names, title, xlabel)
        _, f = files.new("config.toml")
        with f:
            f.write(dump_config(config))
        summary = _summary(replay, counts, seconds)
        _, f = files.new("summary.json")
        with f:
            json.dump(summary, f, indent=2)
            f.write("\n")
        files.commit()
    except BaseException:
        bar.close()
        replay.close()
        files.discard()
        raise
    return summary


@dataclass
class _Counts:
    """What :func:`_write_actions` counted: alarms, warm-up actions, and a bag's t0."""

    alarms: int = 0
    warming: int = 0
    warmup_danger: int = 0  # warm-up actions indicating danger (never alarms)
    origin: float | None = None  # a bag's plot: seconds from its first input


def _write_actions(replay: LogReplay, writer: Any, samples: _Downsampler, bar: Any) -> _Counts:
    """Run the replay, writing ``actions.csv``'s header and one row per action.

    Each action's reward (``M*``, Eq. 17 or 14) and ``M_E`` (Eq. 12) also go to the plot's
    samples, and the rows read to the progress bar.
    """
    names = replay.generator.sensor_names
    head = ["index", "first_line", "last_line", "n_inputs"]
    if replay.action_column is not None:
        head.append("action")
    if replay.time_column is not None:
        head += ["t_start", "t_end"]
    head += ["reward", *(f"M_E_{n}" for n in names), *(f"active_{n}" for n in names)]
    head += ["warming_up", "alarm"]
    if replay.explain:
        head.append("why")
    writer.writerow(head)
    seen = 0
    counts = _Counts()
    for rec in replay:
        res = rec.result
        row: list[object] = [rec.index, rec.first_line, rec.last_line, rec.n_inputs]
        if replay.action_column is not None:
            row.append(rec.label)
        if replay.time_column is not None:
            row += [rec.t_start, rec.t_end]
        row.append(repr(float(res.reward)))
        row += [repr(float(v)) for v in res.evaluations]
        row += [int(bool(a)) for a in res.active]
        row += [int(rec.warming), int(rec.alarm)]
        if replay.explain:
            row.append(rec.why)
        writer.writerow(row)
        counts.alarms += rec.alarm
        counts.warming += rec.warming
        counts.warmup_danger += rec.warming and bool(res.active.any()) and not rec.alarm
        if replay.relative_time and counts.origin is None and rec.t_start is not None:
            counts.origin = rec.t_start
        x = float(rec.index if rec.t_start is None else rec.t_start - (counts.origin or 0.0))
        samples.add(x, np.concatenate(([res.reward], res.evaluations)))
        bar.update(replay.rows - seen)
        seen = replay.rows
    return counts


def _summary(replay: LogReplay, counts: _Counts, seconds: float) -> dict[str, Any]:
    """``summary.json``: rows, actions, skips, alarms, warm-up, what the source adds, speed."""
    return {
        "log": str(replay.path),
        "rows": replay.rows,
        "actions": replay.actions,
        "skipped": replay.skipped,
        "skipped_examples": replay.skipped_examples,
        "alarms": counts.alarms,
        "warming_up_actions": counts.warming,
        "warmup_danger_not_counted": counts.warmup_danger,
        **replay.source_summary(),
        "integration": _integration_name(replay.generator),
        "sensors": list(replay.generator.sensor_names),
        "seconds": round(seconds, 3),
        "rows_per_second": round(replay.rows / seconds, 1) if seconds > 0 else None,
    }
