"""``sgreward calibrate``: set every sensor's constants from a log of normal operation.

A thin layer over :func:`sgreward.replay.log.read_blocks` (a CSV log) or
:func:`sgreward.replay.bag.read_bag_blocks` (a ROS 2 bag),
:func:`sgreward.calibration.fit_calibration` and
:func:`sgreward.calibration.report.write_calibration`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from sgreward._io import output_folder
from sgreward.calibration.fit import SMALL_LOG_CHOICES, Calibration, fit_calibration
from sgreward.calibration.report import capped_lines, support, write_calibration
from sgreward.cli._evaluate import (
    add_action_options,
    add_delimiter_option,
    bag_reading,
    check_action_options,
)
from sgreward.config import SGRConfig, load_config, paper_config
from sgreward.core.sensor import SensorSpec
from sgreward.errors import ConfigError, SensorInputError
from sgreward.replay.bag import bag_sensors, is_bag, read_bag_blocks
from sgreward.replay.log import STDIN, LogReplay, read_blocks, read_header

__all__ = ["add_calibrate_parser", "run_calibrate"]

DESCRIPTION = """\
Set each sensor's SGR constants (min, max, N, delta0, S, k) from a log of normal
operation (a CSV, or a ROS 2 bag read from the topics and fields of --config's sensors),
so that normal operation indicates danger on at most --false-alarm of its actions (over
all sensors and indicators) and departures beyond it do. Writes the config to --out and
calibration.png (each normal action's lowest indicator value against the 0.5 line),
calibration.md and calibration.json (thresholds and how each was found; rates set and
measured; the warm-up) beside it. A fitted tail beyond what the data support is capped at
an empirical bound and reported (--strict: exit status 1 then). The config is read by
`sgreward evaluate --config` and RewardGenerator.from_config.

The sensors are every column but the action's, the time's (--time-column, a column named
'time', or one whose first cell is a date and time such as 2020-03-09 10:14:33) and
label-like columns (anomaly, changepoint, label, labels: a log's answers, not sensors), or
those of --sensors, less those of --exclude. A log too short for the rate gets the
conservative empirical bound (--small-log refuse: refused instead), and the command says
what rate the log supports: in sample, and on time blocks of the log held out in turn.
"""


def add_calibrate_parser(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser],
) -> argparse.ArgumentParser:
    """Register ``sgreward calibrate`` (its ``func`` is :func:`run_calibrate`)."""
    p = subparsers.add_parser(
        "calibrate",
        help="set the sensors' constants from a log of normal operation",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "log",
        metavar="LOG",
        help="the log of normal operation: a CSV, a rosbag2 folder or an .mcap file",
    )
    p.add_argument("--out", required=True, metavar="FILE.toml", help="the config to write")
    p.add_argument(
        "--false-alarm",
        type=float,
        default=1e-3,
        metavar="P",
        help="false-alarm rate per action over all sensors and indicators (default 1e-3)",
    )
    add_action_options(p)
    p.add_argument(
        "--sensors",
        nargs="+",
        metavar="NAME",
        help="the sensor columns (default: every column but --action-column, the time column "
        "and label-like columns: anomaly, changepoint, label, labels)",
    )
    p.add_argument(
        "--exclude",
        nargs="+",
        default=[],
        metavar="NAME",
        help="columns that are not sensors (left out of the default or of --sensors)",
    )
    p.add_argument(
        "--time-column",
        metavar="NAME",
        help="a time column (not a sensor): seconds, or dates and times (2020-03-09 "
        "10:14:33, ISO 8601); default: a column named 'time', else the first whose first "
        "cell is a date and time",
    )
    add_delimiter_option(p)
    p.add_argument(
        "--range",
        action="append",
        default=[],
        metavar="NAME=MIN:MAX",
        help="a sensor's physical range, kept as its min and max (needed for a sensor that is "
        "constant in the log); repeat for several sensors",
    )
    p.add_argument(
        "--config",
        metavar="FILE",
        help="where gamma_e, the integration, beta, gamma_t and the predictor come from: a "
        "sensor's own if FILE has a sensor of that name, else its first sensor's (default: "
        "the paper's config); for a bag, its sensors' topics and fields (needed)",
    )
    p.add_argument(
        "--directions",
        choices=("above", "below", "both", "auto"),
        help="Eq. 1's direction for every sensor written (beyond the paper, whose Eq. 1 "
        "looks upwards): above, below, both, or auto (both where normal readings have room "
        "below them, above where they sit at the floor of their range); default: each "
        "sensor's own in --config, else above",
    )
    p.add_argument(
        "--strict",
        action="store_true",
        help="exit with status 1 if a threshold had to be capped at its empirical bound "
        "(the files are written all the same, the cap reported in calibration.md)",
    )
    p.add_argument(
        "--report",
        type=Path,
        metavar="DIR",
        help="where calibration.png/.md/.json go (default: beside --out)",
    )
    p.add_argument(
        "--keep-svr",
        action="store_true",
        help="keep an SVR predictor even where the linear AR predicts the normal log better "
        "(default: the predictor with the narrower tail of normal errors is kept)",
    )
    p.add_argument(
        "--small-log",
        choices=SMALL_LOG_CHOICES,
        default="bound",
        help="a log with too few actions for a test's rate: bound (default: the conservative "
        "empirical bound, beyond every normal value; the output says what the log supports) "
        "or refuse",
    )
    p.add_argument(
        "--fast-tails",
        action="store_true",
        help="fit the generalized Pareto tails by the profile likelihood (the same maximum, "
        "about 50x faster than scipy's generic fit; default: scipy's)",
    )
    p.add_argument(
        "--state",
        metavar="FILE.npz",
        help="also save the generator as it stands after the normal log (thresholds, "
        "histories, fits): sgreward evaluate --state starts from it, so that the first "
        "actions of a replay can alarm",
    )
    p.add_argument("--skip-bad", action="store_true", help="skip malformed rows and count them")
    p.add_argument("--no-plot", action="store_true", help="do not draw calibration.png")
    p.set_defaults(func=run_calibrate)
    return p


def _ranges(items: list[str]) -> dict[str, tuple[float, float]]:
    out = {}
    for item in items:
        name, _, bounds = item.partition("=")
        low, _, high = bounds.partition(":")
        try:
            out[name.strip()] = (float(low), float(high))
        except ValueError:
            raise ConfigError(
                f"--range {item!r}: expected NAME=MIN:MAX, e.g. collision=0:1", field="range"
            ) from None
    return out


#: A column of this name is the log's time, never a sensor, unless --sensors names it.
TIME_COLUMN = "time"
#: Columns of these names (any case) are a log's labels, never sensors, unless --sensors
#: names them (SKAB's anomaly and changepoint).
LABEL_COLUMNS = ("anomaly", "changepoint", "label", "labels")


def _note(text: str) -> None:
    print(f"note: {text}", file=sys.stderr)


def _csv_sensors(args: argparse.Namespace, log: Path, skip: set[str]) -> tuple[list[str], str]:
    """The sensor columns of a CSV log and its delimiter.

    Without ``--time-column`` a column named ``time``, else the first whose first cell is a
    date and time, is left out as the time (not read: as ``evaluate`` without one).
    """
    header = read_header(log, args.delimiter)
    unknown = [c for c in args.exclude if c not in header.names]
    if unknown:
        raise ConfigError(
            f"--exclude {unknown}: not columns of {log} (its header: {header.names})",
            field="exclude",
        )
    if args.time_column is None and not args.sensors:
        stamped = [c for c in header.stamp_columns() if c not in skip]
        found = TIME_COLUMN if TIME_COLUMN in header.names else next(iter(stamped), None)
        if found is not None:
            skip.add(found)  # as `evaluate`: a "time" column is never a sensor
            _note(f"{log}: column {found!r} taken as time, not a sensor "
                  "(name it in --sensors to calibrate it)")  # fmt: skip
    if args.sensors:
        return list(args.sensors), header.delimiter
    labels = [h for h in header.names if h.lower() in LABEL_COLUMNS and h not in skip]
    if labels:
        _note(f"{log}: columns {labels} look like labels, not sensors: left out (name them "
              "in --sensors to calibrate them)")  # fmt: skip
    names = [h for h in header.names if h and h not in skip and h not in labels]
    return names, header.delimiter


def run_calibrate(args: argparse.Namespace) -> int:
    """``sgreward calibrate``: returns 0; raises :class:`~sgreward.SGRError` on bad input."""
    log, out = Path(args.log), Path(args.out)
    bag = args.log != STDIN and is_bag(log)
    check_action_options(args, bag)
    if bag and args.config is None:
        raise ConfigError(
            "calibrating from a bag needs --config: a config whose [[sensor]] tables name "
            "each sensor's topic and field (sgreward inspect BAG lists them)",
            field="config",
        )
    base = paper_config() if args.config is None else load_config(args.config)
    skip = {c for c in (args.action_column, args.time_column, *args.exclude) if c}
    if args.log == STDIN and not args.sensors:
        raise ConfigError(
            "LOG '-' (standard input) needs --sensors: the header cannot be read twice",
            field="sensors",
        )
    if bag:
        sources = {s.name: s for s in bag_sensors(base)}
        names = args.sensors or list(sources)
        unknown_names = [n for n in names if n not in sources]
        if unknown_names:
            raise ConfigError(f"--sensors {unknown_names} are not sensors of {args.config}")
        names = [n for n in names if n not in args.exclude]
    elif args.log == STDIN:
        names, delimiter = [n for n in args.sensors if n not in args.exclude], args.delimiter
    else:
        names, delimiter = _csv_sensors(args, log, skip)
        names = [n for n in names if n not in args.exclude]
    if not names:
        raise SensorInputError(f"{log}:1: no sensor columns in the header")
    ranges = _ranges(args.range)
    unknown = sorted(set(ranges) - set(names))
    if unknown:
        raise ConfigError(f"--range names {unknown}, which are not sensors {names}")
    predictor = {spec.name: spec.predictor for spec in base.sensors}
    default = base.sensors[0].predictor
    sensors = [
        SensorSpec(n, *ranges[n], predictor=predictor.get(n, default)) if n in ranges else n
        for n in names
    ]
    reader: LogReplay
    if bag:
        reader = read_bag_blocks(log, [sources[n] for n in names], reading=bag_reading(args))
    else:
        reader = read_blocks(
            args.log,
            tuple(names),
            args.inputs_per_action,
            args.action_column,
            args.skip_bad,
            time_column=args.time_column,
            delimiter=delimiter,
        )
    blocks = [block for block, _, _ in reader.blocks()]
    with output_folder(out.parent if str(out.parent) else Path("."), replaces=False):
        cal = _fit(args, blocks, sensors, base)
        write_calibration(cal, out, plot=not args.no_plot, report=args.report)
        if args.state is not None and cal.generator is not None:
            cal.generator.save(args.state)
    if reader.skipped:
        what = "messages" if bag else "rows"
        print(f"sgreward calibrate: skipped {reader.skipped} bad {what}", file=sys.stderr)
    capped = capped_lines(cal)
    for line in capped:
        print(f"sgreward calibrate: {line}", file=sys.stderr)
    for c in cal.sensors:
        if c.replaced is not None:
            print(
                f"sensor {c.name!r}: the linear predictor replaces the SVR (normal errors up to "
                f"{c.error:.4g} against {c.replaced:.4g}; --keep-svr keeps the SVR)"
            )
    if args.directions is not None or any(c.direction != "above" for c in cal.sensors):
        print(
            "Eq. 1 directions: "
            + "; ".join(f"{c.name} {c.direction} ({c.direction_reason})" for c in cal.sensors)
        )
    print(
        f"calibrated {len(names)} sensors from {cal.n_actions} actions ({reader.rows} rows); "
        f"normal actions indicating danger: {cal.measured:.2e} (requested "
        f"{args.false_alarm:g}; warm-up: {cal.warmup} actions) -> {out}"
        + (f" (state: {args.state})" if args.state else "")
    )
    for line in support(cal):
        print(f"what the log supports: {line}")
    if capped and args.strict:
        print(
            f"sgreward calibrate: --strict: {len(capped)} thresholds capped (see "
            "calibration.md); exit status 1",
            file=sys.stderr,
        )
        return 1
    return 0


def _fit(
    args: argparse.Namespace, blocks: list[Any], sensors: list[str | SensorSpec], base: SGRConfig
) -> Calibration:
    """:func:`fit_calibration` with the command's options (a constant column: how to fix)."""
    try:
        return fit_calibration(
            blocks,
            sensors,
            args.false_alarm,
            base=base,
            choose_predictor=not args.keep_svr,
            directions=args.directions,
            progress=lambda line: print(f"sgreward calibrate: {line}", file=sys.stderr),
            small_log=args.small_log,
            fast_tails=args.fast_tails,
        )
    except ConfigError as exc:
        if "is constant" not in str(exc):
            raise
        raise ConfigError(
            f"{exc}; on the command line: --range NAME=MIN:MAX, or --exclude NAME if the "
            "column is not a sensor",
            field="sensors",
        ) from None
