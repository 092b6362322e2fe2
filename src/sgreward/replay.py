"""Replay of a recorded sensor log through SGR: ``sgreward evaluate LOG.csv``.

A log is a CSV file with a header row and one row per input: a column per sensor, named
as the config's sensors, an optional action column (a label that stays constant during
an action) and an optional time column; other columns are ignored. Rows are grouped into
actions either by a fixed count (``inputs_per_action``, Table 2's 100 inputs per action in
the paper) or by runs of equal labels in the action column, and each action is evaluated
by a :class:`~sgreward.RewardGenerator` (Eqs. 1-17) whose state carries over from action to
action, exactly as on the robot::

    from sgreward import RewardGenerator, load_config
    from sgreward.replay import evaluate_log

    generator = RewardGenerator.from_config(load_config("robot.toml"))
    for action in evaluate_log("log.csv", generator, inputs_per_action=100):
        print(action.index, action.first_line, action.reward, action.result.evaluations)

The file is streamed with the :mod:`csv` module: memory stays constant whatever its
length (one action's rows at most, capped by switching to the generator's streaming API
for very long actions). A malformed row (a non-numeric or non-finite cell, an empty cell,
a ragged row) raises :class:`~sgreward.errors.SensorInputError` with a
``LOG.csv:LINE: column 'x': ...`` message, or with ``skip_bad=True`` is skipped and
counted. ``reward`` is the evaluation for learning ``M*`` (Eq. 17 or 14): a log has no
external reward, add ``r_EX`` yourself for Eqs. 30-31.

The command line (:func:`add_evaluate_parser`) writes ``actions.csv`` (one row per action),
``evaluations.png`` (every sensor's ``M_E`` and the reward over the log), ``config.toml``
(the resolved config) and ``summary.json`` into ``--out``; every file is written to a
temporary file in the same directory and renamed into place only when the whole log has
been evaluated, so an error leaves no partial result.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Generator, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from sgreward.config import SGRConfig, dump_config, load_config
from sgreward.errors import ConfigError, SensorInputError
from sgreward.generator import ENGINES, ActionEvaluation, SGRGenerator, make_generator

__all__ = [
    "ActionRecord",
    "LogReplay",
    "add_evaluate_parser",
    "evaluate_log",
    "run_evaluate",
    "write_results",
]

FloatArray = NDArray[np.float64]

#: Rows of one action held in memory before the replay switches to the streaming API.
CHUNK_ROWS = 10_000
#: Most skipped-row messages kept for the report (the count itself is exact).
MAX_SKIPPED_EXAMPLES = 20
#: Most points a plot series keeps; longer logs are averaged into buckets.
PLOT_POINTS = 2000


@dataclass(frozen=True)
class ActionRecord:
    """One evaluated action of a log.

    Attributes:
        index: 0-based action number.
        first_line: Line of the file (1-based, the header is line 1) of its first row.
        last_line: Line of its last row.
        n_inputs: Number of inputs (rows) it holds, skipped rows excluded.
        result: The generator's evaluation: ``reward`` (``M*``), ``evaluations``
            (``M_E`` per sensor, Eq. 12) and ``active``.
        label: The action column's value, if grouped by one.
        t_start: The time column's value at the first row, if a time column is used.
        t_end: The time column's value at the last row.
    """

    index: int
    first_line: int
    last_line: int
    n_inputs: int
    result: ActionEvaluation
    label: str | None = None
    t_start: float | None = None
    t_end: float | None = None

    @property
    def reward(self) -> float:
        """``M*`` of the action (Eq. 17 or 14)."""
        return self.result.reward


class _BadRow(Exception):
    """A malformed row; carries its ``LOG.csv:LINE: ...`` message and column."""

    def __init__(self, message: str, column: str | None):
        super().__init__(message)
        self.column = column


class _Action:
    """The rows of the action being read: a buffer, or an open streaming action."""

    def __init__(self, generator: SGRGenerator, chunk_rows: int):
        self.generator = generator
        self.chunk_rows = chunk_rows
        self.rows: list[list[float]] = []
        self.streaming = False
        self.count = 0
        self.first_line = 0
        self.last_line = 0
        self.label: str | None = None
        self.t_start: float | None = None
        self.t_end: float | None = None

    def add(self, values: list[float], line: int, t: float | None) -> None:
        if self.count == 0:
            self.first_line = line
            self.t_start = t
        self.count += 1
        self.last_line = line
        self.t_end = t
        if self.streaming:
            self.generator.observe(values)
            return
        self.rows.append(values)
        if len(self.rows) >= self.chunk_rows:
            # A very long action: feed it input by input (same numbers, constant memory).
            self.generator.begin_action()
            self.streaming = True
            for row in self.rows:
                self.generator.observe(row)
            self.rows = []

    def finish(self) -> ActionEvaluation:
        if self.streaming:
            return self.generator.end_action()
        return self.generator.evaluate_action(np.array(self.rows, dtype=np.float64))


class LogReplay(Iterator[ActionRecord]):
    """The actions of a sensor log, evaluated one by one as the file is streamed.

    Build it with :func:`evaluate_log`. Iterating reads the file; the counters below are
    up to date after every action.

    Attributes:
        path: The log file.
        generator: The generator evaluating the actions (its state carries over).
        rows: Data rows read so far (blank lines excluded, bad rows included).
        skipped: Bad rows skipped (``skip_bad=True``).
        skipped_examples: The messages of the first skipped rows.
        actions: Actions yielded so far.
        header: The header's column names, once read.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        generator: SGRGenerator,
        inputs_per_action: int | None = None,
        action_column: str | None = None,
        skip_bad: bool = False,
        time_column: str | None = None,
        chunk_rows: int = CHUNK_ROWS,
    ):
        if (inputs_per_action is None) == (action_column is None):
            raise ConfigError(
                "evaluate_log: give exactly one of inputs_per_action (a fixed number of rows "
                "per action) or action_column (a column whose value changes between actions)",
                field="inputs_per_action",
            )
        if inputs_per_action is not None and (
            isinstance(inputs_per_action, bool)
            or not isinstance(inputs_per_action, int)
            or inputs_per_action < 1
        ):
            raise ConfigError(
                f"evaluate_log: inputs_per_action must be an integer >= 1, "
                f"got {inputs_per_action!r}",
                field="inputs_per_action",
            )
        if not isinstance(chunk_rows, int) or chunk_rows < 1:
            raise ConfigError(f"evaluate_log: chunk_rows must be >= 1, got {chunk_rows!r}")
        self.path = Path(path)
        self.generator = generator
        self.inputs_per_action = inputs_per_action
        self.action_column = action_column
        self.time_column = time_column
        self.skip_bad = bool(skip_bad)
        self.chunk_rows = chunk_rows
        self.rows = 0
        self.skipped = 0
        self.skipped_examples: list[str] = []
        self.actions = 0
        self.header: tuple[str, ...] | None = None
        self._it = self._run()

    def __iter__(self) -> LogReplay:
        return self

    def __next__(self) -> ActionRecord:
        return next(self._it)

    def close(self) -> None:
        """Stop reading and close the file."""
        self._it.close()

    # ------------------------------------------------------------------ reading
    def _column_index(self, header: list[str], name: str, role: str) -> int:
        where = [j for j, h in enumerate(header) if h == name]
        if not where:
            raise SensorInputError(
                f"{self.path}:1: column {name!r}: missing from the header ({role}); "
                f"the header has {header}",
                sensor=name if role.startswith("sensor") else None,
            )
        if len(where) > 1:
            raise SensorInputError(
                f"{self.path}:1: column {name!r}: appears {len(where)} times in the header",
                sensor=name if role.startswith("sensor") else None,
            )
        return where[0]

    def _number(self, row: list[str], j: int, name: str, line: int) -> float:
        cell = row[j]
        try:
            value = float(cell)
        except ValueError:
            what = "empty cell" if not cell.strip() else f"{cell!r} is not a number"
            raise _BadRow(f"{self.path}:{line}: column {name!r}: {what}", name) from None
        if not math.isfinite(value):
            raise _BadRow(
                f"{self.path}:{line}: column {name!r}: {cell.strip()!r} is not a finite number",
                name,
            )
        return value

    def _bad(self, exc: _BadRow) -> None:
        if not self.skip_bad:
            raise SensorInputError(
                f"{exc} (pass --skip-bad / skip_bad=True to skip such rows)",
                sensor=exc.column if exc.column in self.generator.sensor_names else None,
            )
        self.skipped += 1
        if len(self.skipped_examples) < MAX_SKIPPED_EXAMPLES:
            self.skipped_examples.append(str(exc))

    def _record(self, action: _Action) -> ActionRecord:
        try:
            result = action.finish()
        except SensorInputError as exc:
            raise SensorInputError(
                f"{self.path}:{action.first_line}-{action.last_line}: {exc}",
                sensor=exc.sensor,
            ) from exc
        record = ActionRecord(
            index=self.actions,
            first_line=action.first_line,
            last_line=action.last_line,
            n_inputs=action.count,
            result=result,
            label=action.label,
            t_start=action.t_start,
            t_end=action.t_end,
        )
        self.actions += 1
        return record

    def _open(self) -> IO[str]:
        try:
            return open(self.path, newline="", encoding="utf-8-sig")
        except OSError as exc:
            raise SensorInputError(f"{self.path}: cannot read the log: {exc.strerror}") from None

    def _run(self) -> Generator[ActionRecord, None, None]:
        names = self.generator.sensor_names
        with self._open() as f:
            reader = csv.reader(f)
            try:
                header = [h.strip() for h in next(reader)]
            except StopIteration:
                raise SensorInputError(
                    f"{self.path}:1: the file is empty; expected a header row naming the "
                    f"sensor columns {list(names)}"
                ) from None
            except (csv.Error, UnicodeDecodeError) as exc:
                raise SensorInputError(f"{self.path}:1: cannot parse the header: {exc}") from None
            self.header = tuple(header)
            sensor_idx = [self._column_index(header, n, "sensor of the config") for n in names]
            act_idx = (
                None
                if self.action_column is None
                else self._column_index(header, self.action_column, "the action column")
            )
            time_idx = (
                None
                if self.time_column is None
                else self._column_index(header, self.time_column, "the time column")
            )
            width = len(header)
            columns = list(zip(sensor_idx, names, strict=True))
            per_action = self.inputs_per_action
            action = _Action(self.generator, self.chunk_rows)
            while True:
                try:
                    row = next(reader)
                except StopIteration:
                    break
                except (csv.Error, UnicodeDecodeError) as exc:
                    line = reader.line_num
                    self.rows += 1
                    self._bad(_BadRow(f"{self.path}:{line}: cannot parse the row: {exc}", None))
                    continue
                if not row:
                    continue  # a blank line
                self.rows += 1
                line = reader.line_num
                try:
                    if len(row) != width:
                        if len(row) < width:
                            missing = header[len(row)]
                            raise _BadRow(
                                f"{self.path}:{line}: column {missing!r}: missing (ragged row: "
                                f"{len(row)} fields, the header has {width})",
                                missing,
                            )
                        raise _BadRow(
                            f"{self.path}:{line}: ragged row: {len(row)} fields, the header "
                            f"has {width} (field {width + 1} has no column)",
                            None,
                        )
                    values = [self._number(row, j, n, line) for j, n in columns]
                    t = (
                        None
                        if time_idx is None
                        else self._number(row, time_idx, header[time_idx], line)
                    )
                    label = None
                    if act_idx is not None:
                        label = row[act_idx].strip()
                        if not label:
                            raise _BadRow(
                                f"{self.path}:{line}: column {header[act_idx]!r}: empty action "
                                "label",
                                header[act_idx],
                            )
                except _BadRow as exc:
                    self._bad(exc)
                    continue
                if act_idx is not None and action.count and label != action.label:
                    yield self._record(action)
                    action = _Action(self.generator, self.chunk_rows)
                action.label = label
                action.add(values, line, t)
                if per_action is not None and action.count == per_action:
                    yield self._record(action)
                    action = _Action(self.generator, self.chunk_rows)
            if action.count:
                yield self._record(action)


def evaluate_log(
    path: str | os.PathLike[str],
    generator: SGRGenerator,
    inputs_per_action: int | None = None,
    action_column: str | None = None,
    skip_bad: bool = False,
    time_column: str | None = None,
) -> LogReplay:
    """Stream a sensor log through a generator, one action at a time.

    Args:
        path: The CSV log: a header row, then one row per input with a column per sensor
            named as ``generator.sensor_names``; other columns are ignored.
        generator: Evaluates the actions; its state carries over between them (and is
            left as after the last action).
        inputs_per_action: Rows per action (the last action may hold fewer).
        action_column: Instead, a column whose value labels the action: a new action
            starts wherever the label changes.
        skip_bad: Skip malformed rows (counted in ``.skipped``) instead of raising.
        time_column: An optional column of numeric times, reported per action.

    Returns:
        A :class:`LogReplay`: an iterator of :class:`ActionRecord` in file order, with
        ``rows``, ``skipped`` and ``skipped_examples`` counters.

    Raises:
        ConfigError: If not exactly one of ``inputs_per_action`` and ``action_column`` is
            given, or ``inputs_per_action < 1``.
        SensorInputError: While iterating: the file is unreadable or empty, a column is
            missing from the header, or (without ``skip_bad``) a row is malformed; the
            message starts with ``LOG.csv:LINE: column 'x':``.
    """
    return LogReplay(path, generator, inputs_per_action, action_column, skip_bad, time_column)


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


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


class _TempFiles:
    """Files written under temporary names in their final directory, renamed on commit."""

    def __init__(self, out: Path):
        self.out = out
        self.pending: list[tuple[Path, Path]] = []

    def new(self, name: str) -> tuple[Path, IO[str]]:
        fd, tmp = tempfile.mkstemp(dir=self.out, prefix=f".{name}.", suffix=".tmp")
        self.pending.append((Path(tmp), self.out / name))
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; results are ordinary files
        return Path(tmp), os.fdopen(fd, "w", newline="", encoding="utf-8")

    def commit(self) -> None:
        for tmp, final in self.pending:
            os.replace(tmp, final)
        self.pending = []

    def discard(self) -> None:
        for tmp, _ in self.pending:
            tmp.unlink(missing_ok=True)
        self.pending = []


def _integration_name(generator: SGRGenerator) -> str | None:
    integration = getattr(generator, "integration", None)
    name = getattr(integration, "name", integration)
    return name if isinstance(name, str) else None


def _check_out(out: Path) -> None:
    """Create ``out`` and prove it writable, before any reading."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".write-test.")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(
            f"--out {out}: cannot write results there: {exc.strerror or exc}", field="out"
        ) from None


def write_results(
    replay: LogReplay,
    out: str | os.PathLike[str],
    config: SGRConfig,
    plot: bool = True,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Run a replay to the end and write its results atomically into ``out``.

    Writes ``actions.csv`` (``index, first_line, last_line, n_inputs`` [, ``action``]
    [, ``t_start, t_end``], ``reward``, ``M_E_<sensor>``..., ``active_<sensor>``... as 0/1),
    ``evaluations.png`` (unless ``plot`` is false), ``config.toml`` and ``summary.json``.
    Nothing is renamed into place unless the whole log was evaluated.

    Args:
        replay: From :func:`evaluate_log`, not yet iterated.
        out: The output directory (created if needed).
        config: The resolved config, written as ``config.toml``.
        plot: Draw ``evaluations.png``.
        progress: Show a tqdm bar of rows on stderr (``None``: only on a terminal).

    Returns:
        The summary (also ``summary.json``): rows, actions, skipped rows, seconds, rows/s.

    Raises:
        ConfigError: If ``out`` cannot be written.
        SensorInputError: As :func:`evaluate_log`; no result file is left behind.
    """
    from tqdm import tqdm

    out_dir = Path(out)
    _check_out(out_dir)
    names = replay.generator.sensor_names
    files = _TempFiles(out_dir)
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
            writer = csv.writer(f, lineterminator="\n")
            head = ["index", "first_line", "last_line", "n_inputs"]
            if replay.action_column is not None:
                head.append("action")
            if replay.time_column is not None:
                head += ["t_start", "t_end"]
            head += ["reward", *(f"M_E_{n}" for n in names), *(f"active_{n}" for n in names)]
            writer.writerow(head)
            seen = 0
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
                writer.writerow(row)
                x = float(rec.index if rec.t_start is None else rec.t_start)
                samples.add(x, np.concatenate(([res.reward], res.evaluations)))
                bar.update(replay.rows - seen)
                seen = replay.rows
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
            _plot(tmp, samples, names, title, xlabel)
        _, f = files.new("config.toml")
        with f:
            f.write(dump_config(config))
        summary: dict[str, Any] = {
            "log": str(replay.path),
            "rows": replay.rows,
            "actions": replay.actions,
            "skipped": replay.skipped,
            "skipped_examples": replay.skipped_examples,
            "integration": _integration_name(replay.generator),
            "sensors": list(names),
            "seconds": round(seconds, 3),
            "rows_per_second": round(replay.rows / seconds, 1) if seconds > 0 else None,
        }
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


# ---------------------------------------------------------------------- command line
def add_evaluate_parser(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser],
) -> argparse.ArgumentParser:
    """Register ``sgreward evaluate`` (its ``func`` is :func:`run_evaluate`)."""
    p = subparsers.add_parser(
        "evaluate",
        help="replay a recorded sensor log (CSV) through SGR",
        description=(
            "Evaluate every action of a recorded sensor log with SGR. The CSV has a header "
            "row and a column per sensor named as in the config (other columns are ignored). "
            "Writes actions.csv, evaluations.png, config.toml and summary.json into --out."
        ),
    )
    p.add_argument("log", metavar="LOG.csv", help="the sensor log")
    p.add_argument("--config", required=True, metavar="FILE", help="the SGR config (TOML)")
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument(
        "--inputs-per-action", type=int, metavar="N", help="a fixed number of rows per action"
    )
    group.add_argument(
        "--action-column",
        metavar="NAME",
        help="a column labelling the action; a new action starts where the label changes",
    )
    p.add_argument("--time-column", metavar="NAME", help="a column of times, reported per action")
    p.add_argument(
        "--integration",
        choices=("logarithmic", "weighted_average"),
        help="override the config's integration method (Eq. 16 or Eq. 15)",
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="fast",
        help="evaluation engine (default: fast; reference: the literal per-input loop)",
    )
    p.add_argument("--out", metavar="DIR", help="output directory (default: ./<log name>-sgr)")
    p.add_argument("--skip-bad", action="store_true", help="skip malformed rows and count them")
    p.add_argument("--no-plot", action="store_true", help="do not draw evaluations.png")
    p.set_defaults(func=run_evaluate)
    return p


def run_evaluate(args: argparse.Namespace) -> int:
    """``sgreward evaluate``: returns 0; raises :class:`~sgreward.SGRError` on bad input."""
    log = Path(args.log)
    out = Path(args.out) if args.out else Path.cwd() / f"{log.stem}-sgr"
    config = load_config(args.config)
    _check_out(out)
    generator = make_generator(config, args.integration, args.engine)
    replay = evaluate_log(
        log,
        generator,
        inputs_per_action=args.inputs_per_action,
        action_column=args.action_column,
        skip_bad=args.skip_bad,
        time_column=args.time_column,
    )
    summary = write_results(replay, out, config, plot=not args.no_plot)
    if summary["skipped"]:
        print(
            f"sgreward evaluate: skipped {summary['skipped']} bad rows; first: "
            + "; ".join(summary["skipped_examples"][:3]),
            file=sys.stderr,
        )
    print(
        f"evaluated {summary['actions']} actions from {summary['rows']} rows "
        f"({summary['skipped']} skipped) in {summary['seconds']:.2f} s "
        f"({summary['rows_per_second']} rows/s) -> {out}"
    )
    return 0
