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

from sgreward._io import STDIN, log_header, output_folder
from sgreward.calibration.fit import fit_calibration
from sgreward.calibration.report import capped_lines, write_calibration
from sgreward.cli.evaluate import add_action_options, bag_reading, check_action_options
from sgreward.config import load_config, paper_config
from sgreward.core.sensor import SensorSpec
from sgreward.errors import ConfigError, SensorInputError
from sgreward.replay.bag import bag_sensors, is_bag, read_bag_blocks
from sgreward.replay.log import LogReplay, read_blocks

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
        help="the sensor columns (default: every column but --action-column, --time-column "
        "and a column named 'time')",
    )
    p.add_argument("--time-column", metavar="NAME", help="a time column (not a sensor)")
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
    skip = {c for c in (args.action_column, args.time_column) if c}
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
    else:
        header = log_header(log)
        if args.time_column is None and TIME_COLUMN in header and not args.sensors:
            skip.add(TIME_COLUMN)  # as `evaluate`: a "time" column is never a sensor
            print(f"note: {log}: column {TIME_COLUMN!r} taken as time, not a sensor "
                  "(name it in --sensors to calibrate it)", file=sys.stderr)  # fmt: skip
        names = args.sensors or [h for h in header if h and h not in skip]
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
            log, tuple(names), args.inputs_per_action, args.action_column, args.skip_bad
        )
    blocks = [block for block, _, _ in reader.blocks()]
    with output_folder(out.parent if str(out.parent) else Path("."), replaces=False):
        cal = fit_calibration(
            blocks,
            sensors,
            args.false_alarm,
            base=base,
            choose_predictor=not args.keep_svr,
            directions=args.directions,
            progress=lambda line: print(f"sgreward calibrate: {line}", file=sys.stderr),
        )
        write_calibration(cal, out, plot=not args.no_plot, report=args.report)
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
    )
    if capped and args.strict:
        print(
            f"sgreward calibrate: --strict: {len(capped)} thresholds capped (see "
            "calibration.md); exit status 1",
            file=sys.stderr,
        )
        return 1
    return 0
