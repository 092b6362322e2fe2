"""``sgreward evaluate``: replay a recorded sensor log through SGR (command line).

A thin layer over :func:`sgreward.replay.evaluate_log` (a CSV log),
:func:`sgreward.replay.bag.evaluate_bag` (a ROS 2 bag: a rosbag2 folder or an ``.mcap``
file) and :func:`sgreward.replay.report.write_replay`.

Several logs in one call (``sgreward evaluate A.csv B.csv ... --out DIR``) pay the
start-up (imports, the compiled kernels) once: each log is evaluated from the same
starting state (``--state``, else fresh) into ``DIR/<name>/``, and ``DIR/logs.csv`` has a
row per log. ``--state FILE.npz`` (``sgreward calibrate --state``) starts every replay
from the generator as it stood after the normal log: thresholds, histories and fits
learned, so the first inputs of a replay are judged, not warmed up on.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
from pathlib import Path
from typing import Any

from sgreward._io import TempFiles, output_folder
from sgreward.config import SGRConfig, load_config
from sgreward.core.generator import RewardGenerator
from sgreward.engines import ENGINES, SGRGenerator, make_generator
from sgreward.errors import ConfigError
from sgreward.registry import integration_names
from sgreward.replay.bag import REORDER_WINDOW, BagReading, bag_sensors, evaluate_bag, is_bag
from sgreward.replay.log import STDIN, LogReplay, evaluate_log
from sgreward.replay.report import write_replay

__all__ = ["add_evaluate_parser", "run_evaluate"]


def add_evaluate_parser(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser],
) -> argparse.ArgumentParser:
    """Register ``sgreward evaluate`` (its ``func`` is :func:`run_evaluate`)."""
    p = subparsers.add_parser(
        "evaluate",
        help="replay a recorded sensor log (CSV or a ROS 2 bag) through SGR",
        description=(
            "Evaluate every action of a recorded sensor log with SGR. A CSV has a header "
            "row and a column per sensor named as in the config (other columns are ignored). "
            "A ROS 2 bag (a rosbag2 folder, sqlite3 or MCAP storage, or an .mcap file; needs "
            "the [ros] extra) is read from each sensor's topic and field in the config. "
            "Writes actions.csv (warm-up actions marked, never alarms), evaluations.png, "
            "config.toml and summary.json into --out."
        ),
    )
    p.add_argument(
        "log",
        metavar="LOG",
        nargs="+",
        help="the sensor log: a CSV file (- for stdin), a rosbag2 folder or an .mcap file; "
        "several logs: each from the same starting state, into --out DIR/<name>/",
    )
    p.add_argument("--config", required=True, metavar="FILE", help="the SGR config (TOML)")
    add_action_options(p)
    p.add_argument(
        "--time-column",
        metavar="NAME",
        help="a CSV column of times, reported per action: seconds, or dates and times "
        "(2020-03-09 10:14:33, ISO 8601; UTC unless the stamp has an offset)",
    )
    add_delimiter_option(p)
    p.add_argument(
        "--state",
        metavar="FILE.npz",
        help="start from this generator state (sgreward calibrate --state writes it: the "
        "generator after the normal log), so that the first actions are not a warm-up; "
        "it must be saved for --config's sensors",
    )
    p.add_argument(
        "--integration",
        choices=integration_names(),  # sgreward.registry.INTEGRATIONS
        help="override the config's integration method (the paper's: logarithmic, Eq. 16, "
        "or weighted_average, Eq. 15)",
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="fast",
        help="evaluation engine (default: fast; reference: the literal per-input loop)",
    )
    p.add_argument("--out", metavar="DIR", help="output directory (default: ./<log name>-sgr)")
    p.add_argument(
        "--skip-bad", action="store_true", help="skip malformed rows (bag: messages), count them"
    )
    p.add_argument(
        "--why",
        action="store_true",
        help="add a column 'why' to actions.csv: per sensor that indicated danger, the "
        "indicators below 0.5 (E_M Eq. 1, E_P Eq. 4, E_T Eq. 7); fast engine only",
    )
    p.add_argument("--no-plot", action="store_true", help="do not draw evaluations.png")
    p.set_defaults(func=run_evaluate)
    return p


def add_delimiter_option(p: argparse.ArgumentParser) -> None:
    """``--delimiter`` (shared by ``evaluate`` and ``calibrate``)."""
    p.add_argument(
        "--delimiter",
        metavar="CHAR",
        help="CSV: the delimiter (',', ';', 'tab' or another character); default: whichever "
        "of ',', ';' and a tab splits the header line into the most fields",
    )


def add_action_options(p: argparse.ArgumentParser) -> None:
    """How a log is cut into actions (shared by ``evaluate`` and ``calibrate``)."""
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument(
        "--inputs-per-action", type=int, metavar="N", help="a fixed number of inputs per action"
    )
    group.add_argument(
        "--action-column",
        metavar="NAME",
        help="CSV: a column labelling the action; a new action starts where the label changes",
    )
    group.add_argument(
        "--action-duration",
        type=float,
        metavar="SECONDS",
        help="bag: actions of a fixed duration, from the first input",
    )
    group.add_argument(
        "--action-topic",
        metavar="TOPIC",
        help="bag: a topic of action labels; a new action starts where the label changes",
    )
    p.add_argument(
        "--action-field",
        default="data",
        metavar="PATH",
        help="bag: the label's field in --action-topic's messages (default: data)",
    )
    p.add_argument(
        "--clock-topic",
        metavar="TOPIC",
        help="bag: the topic whose messages make inputs (default: the first sensor's)",
    )
    p.add_argument(
        "--reorder-window",
        type=float,
        default=REORDER_WINDOW,
        metavar="SECONDS",
        help=f"bag: seconds of header stamps held to merge topics in stamp order "
        f"(default {REORDER_WINDOW:g})",
    )


def check_action_options(args: argparse.Namespace, bag: bool) -> None:
    """Refuse the options of the other kind of log."""
    if bag and args.action_column is not None:
        raise ConfigError("--action-column is for a CSV log; for a bag use --action-topic")
    if bag and getattr(args, "time_column", None):
        raise ConfigError("--time-column is for a CSV log; a bag's inputs carry their times")
    if bag and getattr(args, "delimiter", None):
        raise ConfigError("--delimiter is for a CSV log, not a ROS 2 bag")
    if not bag:
        for flag, value in (
            ("--action-duration", args.action_duration),
            ("--action-topic", args.action_topic),
            ("--clock-topic", args.clock_topic),
        ):
            if value is not None:
                raise ConfigError(f"{flag} is for a ROS 2 bag (a folder or an .mcap file)")


def bag_reading(args: argparse.Namespace) -> BagReading:
    """How the bag is cut into actions, from :func:`add_action_options`' options."""
    return BagReading(
        args.inputs_per_action, args.action_duration, args.action_topic, args.action_field,
        args.skip_bad, args.clock_topic, args.reorder_window,
    )  # fmt: skip


def run_evaluate(args: argparse.Namespace) -> int:
    """``sgreward evaluate``: returns 0; raises :class:`~sgreward.SGRError` on bad input."""
    logs = [str(log) for log in args.log]
    if STDIN in logs and len(logs) > 1:
        raise ConfigError("LOG '-' (standard input) cannot be one of several logs", field="log")
    config = load_config(args.config)
    check_engine(config, args.engine)
    if args.why and args.engine != "fast":
        raise ConfigError("--why reads the fast engine's per-input traces: use --engine fast")
    start = starting_generator(config, args.integration, args.engine, args.state)
    if len(logs) == 1:
        out = Path(args.out) if args.out else Path.cwd() / f"{_stem(logs[0])}-sgr"
        _evaluate_one(args, logs[0], out, config, start)
        return 0
    if not args.out:
        raise ConfigError("several logs need --out DIR (each log goes to DIR/<name>/)")
    root = Path(args.out)
    rows: list[dict[str, Any]] = []
    with output_folder(root, replaces=False):
        for log, name in zip(logs, _names(logs), strict=True):
            summary = _evaluate_one(args, log, root / name, config, start.copy())
            rows.append({"log": log, "out": name, **{k: summary[k] for k in _LOG_FIELDS}})
        files = TempFiles(root)
        _, fh = files.new("logs.csv")
        with fh:
            text = io.StringIO()
            writer = csv.DictWriter(text, ["log", "out", *_LOG_FIELDS], lineterminator="\n")
            writer.writeheader()
            writer.writerows(rows)
            fh.write(text.getvalue())
        files.commit()
    alarms = sum(int(r["alarms"]) for r in rows)
    print(f"evaluated {len(rows)} logs ({alarms} alarm actions in all) -> {root / 'logs.csv'}")
    return 0


#: What ``logs.csv`` holds per log (from each log's ``summary.json``).
_LOG_FIELDS = ("rows", "actions", "skipped", "alarms", "warming_up_actions", "seconds")


def _stem(log: str) -> str:
    path = Path(log)
    return "stdin" if log == STDIN else (path.name if path.is_dir() else path.stem)


def _names(logs: list[str]) -> list[str]:
    """A folder name per log: its stem, or ``parent-stem`` where stems repeat.

    Raises:
        ConfigError: If two logs would still share a name (the same file given twice).
    """
    stems = [_stem(log) for log in logs]
    if len(set(stems)) < len(stems):
        stems = [f"{Path(log).parent.name}-{stem}" for log, stem in zip(logs, stems, strict=True)]
    repeated = sorted({s for s in stems if stems.count(s) > 1})
    if repeated:
        raise ConfigError(f"two logs would share the output folder(s) {repeated}: name each once")
    return stems


def starting_generator(
    config: SGRConfig, integration: str | None, engine: str, state: str | None
) -> SGRGenerator:
    """The generator a replay starts from: fresh, or loaded from ``--state``.

    Raises:
        ConfigError: If the state is not for ``config``'s sensors and settings, or
            ``--engine reference`` is asked with a state.
    """
    if state is None:
        return make_generator(config, integration, engine)
    if engine != "fast":
        raise ConfigError("--state is a state of the fast engine: use --engine fast")
    gen = RewardGenerator.load(state)
    fresh = RewardGenerator.from_config(config, integration)
    theirs = (gen.specs, gen.gamma_e, gen.delta_update, gen.delta_scope)
    if theirs != (fresh.specs, fresh.gamma_e, fresh.delta_update, fresh.delta_scope):
        raise ConfigError(
            f"--state {state}: saved for other sensors or constants than "
            f"{config.source or 'the config'} (recalibrate with sgreward calibrate --state, "
            "or leave --state out)",
            field="state",
        )
    gen.integration = fresh.integration
    return gen


def _evaluate_one(
    args: argparse.Namespace, name: str, out: Path, config: SGRConfig, generator: SGRGenerator
) -> dict[str, Any]:
    """Evaluate one log into ``out`` and print what it found; its summary."""
    log = Path(name)  # "-" is standard input (sgreward.replay._source.open_log)
    bag = name != STDIN and is_bag(log)
    check_action_options(args, bag)
    with output_folder(out):  # checked before reading; removed if the run fails and it is empty
        replay: LogReplay
        if bag:
            replay = evaluate_bag(log, generator, bag_sensors(config), reading=bag_reading(args))
        else:
            replay = evaluate_log(
                name,
                generator,
                inputs_per_action=args.inputs_per_action,
                action_column=args.action_column,
                skip_bad=args.skip_bad,
                time_column=args.time_column,
                delimiter=args.delimiter,
            )
        replay.explain = bool(args.why)
        summary = write_replay(replay, out, config, plot=not args.no_plot)
    what = "messages" if bag else "rows"
    if summary["skipped"]:
        print(
            f"sgreward evaluate: skipped {summary['skipped']} bad {what}; first: "
            + "; ".join(summary["skipped_examples"][:3]),
            file=sys.stderr,
        )
    print(
        f"evaluated {summary['actions']} actions from {summary['rows']} rows "
        f"({summary['skipped']} skipped) in {summary['seconds']:.2f} s "
        f"({summary['rows_per_second']} rows/s) -> {out}"
    )
    print(
        f"alarms: {summary['alarms']} actions; warming up: {summary['warming_up_actions']} "
        f"actions (never counted as alarms"
        + (
            f"; {summary['warmup_danger_not_counted']} of them indicated danger)"
            if summary["warmup_danger_not_counted"]
            else ")"
        )
        + (f"; times: {summary['time']}" if bag else "")
    )
    return summary


def check_engine(config: SGRConfig, engine: str) -> None:
    """The reference engine follows the paper's Eq. 1 only: refuse other directions."""
    other = [s.name for s in config.sensors if s.direction != "above"]
    if engine == "reference" and other:
        raise ConfigError(
            f"--engine reference implements Eq. 1 upwards only (the paper's); sensors {other} "
            "have another direction: use --engine fast"
        )
