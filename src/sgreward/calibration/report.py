"""A calibration's outputs: the config file, ``calibration.png`` and a report.

:func:`write_calibration` writes, atomically (nothing appears unless all is written):

* the config (``--out``, e.g. ``sensors.toml``) that :func:`sgreward.load_config`,
  ``sgreward evaluate`` and :meth:`sgreward.RewardGenerator.from_config` read, with the
  calibration's facts in a comment at its head;
* ``calibration.png`` beside it: per sensor and indicator, the lowest value the indicator
  took in each normal action, against the 0.5 line (below it: a false alarm);
* ``calibration.md`` and ``calibration.json`` beside it: what was set and why, and each
  indicator's rate as set and as measured on the normal data.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from sgreward._io import TempFiles
from sgreward._types import FloatArray
from sgreward.calibration._tail import CAP_FACTOR, TailEstimate
from sgreward.calibration.fit import INDICATORS, Calibration, SensorCalibration
from sgreward.config import dump_config
from sgreward.core.indicators import magnitude, no_input, predictability
from sgreward.core.sensor import SensorSpec

__all__ = ["calibration_summary", "capped_lines", "support", "write_calibration"]


def calibration_summary(cal: Calibration) -> dict[str, Any]:
    """The content of ``calibration.json``."""
    sensors = []
    for found, spec in zip(cal.sensors, cal.config.sensors, strict=True):
        sensors.append(
            {
                "name": found.name,
                "kind": found.kind,
                "level": found.level,
                "direction": found.direction,
                "direction_reason": found.direction_reason,
                "magnitude_threshold": found.theta,
                "magnitude_threshold_below": found.theta_below,
                "predictor": spec.predictor.kind,
                "prediction_error_threshold": found.error,
                "svr_error_threshold_replaced": found.replaced,
                "zero_run_threshold": None if math.isinf(found.zeros) else found.zeros,
                "set": {
                    k: v
                    for k, v in zip(
                        ("min", "max", "n", "delta0", "s", "k"),
                        (spec.min, spec.max, spec.n, spec.delta0, spec.s, spec.k),
                        strict=True,
                    )
                },
                "rate_set": dict(zip(INDICATORS, found.rate, strict=True)),
                "rate_measured": dict(zip(INDICATORS, found.measured, strict=True)),
                "method": found.methods,
                "tails": {
                    **{
                        name: None if tail is None else _tail(tail)
                        for name, tail in zip(INDICATORS, found.tails, strict=True)
                    },
                    "magnitude_below": None
                    if found.tail_below is None
                    else _tail(found.tail_below),
                },
                "warmup_actions": found.warmup,
            }
        )
    return {
        "false_alarm": cal.false_alarm,
        "actions": cal.n_actions,
        "any_sensor_rate_measured": cal.measured,
        "warmup_actions": cal.warmup,
        "warmup_alarms": cal.warmup_alarms,
        "capped": [{"sensor": name, "test": test} for name, test in cal.capped],
        "directions": {found.name: found.direction for found in cal.sensors},
        "tests": cal.tests,
        "held_out_blocks": None
        if cal.blocks is None
        else {
            "rate": cal.blocks.rate,
            "worst": cal.blocks.worst,
            "rates": list(cal.blocks.rates),
            "actions": list(cal.blocks.actions),
        },
        "support": support(cal),
        "sensors": sensors,
    }


def _finite(v: float | None) -> float | str | None:
    return v if v is None or math.isfinite(v) else "inf"


def _tail(tail: TailEstimate) -> dict[str, Any]:
    return {
        "method": tail.method,
        "value": tail.value,
        "fitted": _finite(tail.fitted),
        "bound": tail.bound,
        "largest_normal": tail.largest,
    }


#: What each test's threshold is a threshold of, for the report.
_STATISTIC = {
    "magnitude": "running mean (Eq. 2)",
    "magnitude_below": "running mean (Eq. 2), below",
    "predictability": "prediction error (Eq. 5)",
    "no_input": "zero run (Eq. 8)",
}


def capped_lines(cal: Calibration) -> list[str]:
    """One sentence per capped threshold (for stderr and ``calibration.md``)."""
    lines = []
    for found in cal.sensors:
        tails = [*zip(INDICATORS, found.tails, strict=True), ("magnitude_below", found.tail_below)]
        for name, tail in tails:
            if tail is None or tail.method != "capped":
                continue
            fitted = "no finite value" if tail.fitted is None or math.isinf(tail.fitted) else (
                f"{tail.fitted:.6g}"
            )  # fmt: skip
            extreme = "smallest" if name == "magnitude_below" else "largest"
            lines.append(
                f"sensor {found.name!r}, {name} test: the fitted tail put the threshold of the "
                f"{_STATISTIC[name]} at {fitted}, beyond what the data support ({extreme} "
                f"normal value {tail.largest:.6g}); capped at the empirical bound "
                f"{tail.bound:.6g} (median + {CAP_FACTOR:g} x the {extreme} value's distance "
                "from it)"
            )
    return lines


def support(cal: Calibration) -> list[str]:
    """What a calibration's log can and cannot show about its rate, one sentence each.

    ``n`` actions after the warm-up resolve rates down to ``1 / n`` only: a rate of 0 in
    sample says the rate is below ``3 / n`` at 95% confidence (the rule of three); a test
    whose threshold is the conservative bound or a capped tail has an own rate that the log
    cannot measure below ``1 / n``; and with ``t`` tests the empirical quantile needs
    ``n p >= 10`` at each test's rate ``p = false_alarm / t``, i.e. ``false_alarm >= 10 t /
    n``.
    """
    n = max(cal.n_actions - cal.warmup, 1)
    tests = max(cal.tests, 1)
    lines = []
    if cal.measured == 0:
        lines.append(
            f"no normal action of {n} indicated danger in sample: this says the rate is below "
            f"{min(3.0 / n, 1.0):.2g} (95%, 3/n), not that it is {cal.false_alarm:g} or 0; the "
            f"log cannot show a rate below 1/n = {1.0 / n:.2g}"
        )
    weak = [(s.name, test) for s in cal.sensors for test, m in s.methods.items() if m == "bound"]
    if weak or cal.capped:
        lines.append(
            f"{len(weak)} thresholds at the conservative bound (too few actions for the rate) "
            f"and {len(cal.capped)} capped: each lies beyond every normal value, and its own "
            f"rate is below 1/n = {1.0 / n:.2g} but not known more closely from this log"
        )
    need = 10.0 * tests / n
    if cal.false_alarm < need:
        actions = math.ceil(10.0 * tests / cal.false_alarm)
        lines.append(
            (
                f"every threshold empirical needs false_alarm >= {need:.2g}"
                if need <= 0.5
                else "no false_alarm up to 0.5 makes every threshold empirical"
            )
            + f" (10 x {tests} tests / {n} actions), or {actions} normal actions at "
            f"{cal.false_alarm:g}"
        )
    if cal.blocks is not None:
        b = cal.blocks
        lines.append(
            f"held out across {len(b.rates)} time blocks of the log, the tests fire on "
            f"{b.rate:.2g} of normal actions on average and on {b.worst:.2g} in the worst "
            "block (blocks: "
            + ", ".join(f"{r:.2g}" for r in b.rates)
            + f"; requested {cal.false_alarm:g}): "
            + (
                f"expect up to {b.worst:.2g} on later normal operation of a machine that drifts"
                if b.worst > 0
                else f"no block fired, which says less than {3.0 / min(b.actions):.2g} (3/m, "
                f"{min(b.actions)} actions a block), and nothing of a machine that drifts "
                "further than the log"
            )
        )
    return lines


def _rate(v: float) -> str:
    return "off" if v == 0 else f"{v:.2e}"


def _markdown(cal: Calibration, summary: dict[str, Any], out: Path) -> str:
    lines = [
        f"# Calibration of {out.name}",
        "",
        f"{cal.n_actions} actions of normal operation; requested false-alarm rate "
        f"{cal.false_alarm:g} per action over all sensors and indicators; measured on the "
        f"same data: {cal.measured:.2e} (the {cal.warmup} warm-up actions left out).",
        "",
        "| sensor | kind | Eq. 1 direction | level | Eq. 1 fires above (mean) | Eq. 1 below "
        "(mean) | predictor | Eq. 4 above (error) | Eq. 7 above (zeros) | rate set M / P / T "
        "| measured M / P / T | threshold from M / P / T |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary["sensors"]:
        zeros = "off" if s["zero_run_threshold"] is None else f"{s['zero_run_threshold']:.1f}"
        rates = " / ".join(_rate(v) for v in s["rate_set"].values())
        measured = " / ".join(f"{v:.2e}" for v in s["rate_measured"].values())
        predictor = s["predictor"]
        if s["svr_error_threshold_replaced"] is not None:
            predictor += f" (SVR's errors up to {s['svr_error_threshold_replaced']:.6g})"
        methods = " / ".join(s["method"].values())
        below = s["magnitude_threshold_below"]
        above = "off" if s["direction"] == "below" else f"{s['magnitude_threshold']:.6g}"
        lines.append(
            f"| {s['name']} | {s['kind']} | {s['direction']} | {s['level']:.6g} | {above} "
            f"| {'off' if below is None else f'{below:.6g}'} "
            f"| {predictor} | {s['prediction_error_threshold']:.6g} | {zeros} | {rates} "
            f"| {measured} | {methods} |"
        )
    capped = capped_lines(cal)
    lines += [
        "",
        "Thresholds come from the empirical quantile where the log holds enough actions, "
        "else from a generalized Pareto tail (gpd); a fitted tail beyond the empirical bound "
        f"(median + {CAP_FACTOR:g} x the largest normal value's distance from it) is capped "
        "there (capped), so that no test is silently switched off.",
    ]
    if capped:
        lines += ["", "## Capped thresholds", "", *(f"* {line}." for line in capped)]
    said = support(cal)
    if said:
        lines += ["", "## What this log supports", "", *(f"* {line}." for line in said)]
    lines += [
        "",
        "## Directions of Eq. 1",
        "",
        "Beyond the paper (whose Eq. 1 looks upwards only): `below` mirrors Eq. 1's sigmoid "
        "around the threshold, `both` takes the more dangerous of the two.",
        "",
        *(f"* {s.name}: {s.direction} ({s.direction_reason})." for s in cal.sensors),
    ]
    lines += [
        "",
        "## Warm-up",
        "",
        f"The first {cal.warmup} actions are a warm-up (a sensor's predictor has not yet "
        "been fitted on a full history, or its threshold has seen no data): `sgreward "
        "evaluate` marks them `warming_up` and never counts them as alarms. "
        f"{cal.warmup_alarms} of them indicated danger on this log. Per sensor: "
        + ", ".join(f"{s['name']} {s['warmup_actions']}" for s in summary["sensors"])
        + ".",
        "",
        "A *silent* sensor (mostly 0 in normal operation) has Eq. 7 switched off. SGR cannot "
        "see a sensor stuck at a normal non-zero value, nor, where Eq. 1 looks upwards only "
        "(`above`, the paper's), a fall of the level.",
    ]
    return "\n".join(lines) + "\n"


def _lowest(found: SensorCalibration, spec: SensorSpec) -> list[FloatArray]:
    """Per action, the lowest value of each indicator implied by the per-action maxima."""
    mu, err, zeros = found.maxima
    e_m = magnitude(mu, spec.delta0, spec.max, spec.n)  # Eq. 1
    if found.direction != "above" and found.mu_min is not None:
        mirrored = magnitude(2.0 * spec.delta0 - found.mu_min, spec.delta0, spec.max, spec.n)
        e_m = mirrored if found.direction == "below" else np.minimum(e_m, mirrored)
    return [
        e_m,
        predictability(err, spec.s),  # Eq. 4
        no_input(zeros, spec.k),  # Eq. 7
    ]


def _plot(cal: Calibration, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = len(cal.sensors)
    fig = Figure(figsize=(12, 2.4 * n + 0.8), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 3, squeeze=False, sharex=True)
    titles = ("magnitude E_M (Eq. 1)", "predictability E_P (Eq. 4)", "no input E_T (Eq. 7)")
    for r, (found, spec) in enumerate(zip(cal.sensors, cal.config.sensors, strict=True)):
        for c, values in enumerate(_lowest(found, spec)):
            ax = axes[r, c]
            ax.plot(np.arange(values.shape[0]), values, ".", ms=1.5, color=f"C{c}")
            ax.axhline(0.5, color="0.3", lw=0.8, ls="--")
            ax.set_ylim(-0.03, 1.03)
            rate = found.rate[c]
            ax.set_title(
                f"{found.name}: {titles[c]}, rate {_rate(rate)}, measured {found.measured[c]:.1e}",
                fontsize=8,
            )
            if c == 0:
                ax.set_ylabel("lowest per action")
    for c in range(3):
        axes[-1, c].set_xlabel("normal action")
    fig.suptitle(
        f"Calibration: each normal action's lowest indicator value; below the dashed 0.5 "
        f"line it is a false alarm (requested {cal.false_alarm:g} per action in all)",
        fontsize=10,
    )
    fig.savefig(path, format="png", dpi=100)


def write_calibration(
    cal: Calibration, out: Path, plot: bool = True, report: Path | None = None
) -> dict[str, Any]:
    """Write the config to ``out`` and ``calibration.*`` beside it (or in ``report``), atomically.

    Returns:
        The summary (``calibration.json``).
    """
    folder = out.parent if report is None else report
    folder.mkdir(parents=True, exist_ok=True)
    files = TempFiles(folder)
    config_files = files if folder.resolve() == out.parent.resolve() else TempFiles(out.parent)
    summary = calibration_summary(cal)
    head = (
        f"# Calibrated by sgreward calibrate from {cal.n_actions} actions of normal "
        f"operation, false-alarm rate {cal.false_alarm:g} per action "
        f"({'calibration.md' if report is None else folder / 'calibration.md'}).\n\n"
    )
    try:
        texts = {
            "calibration.md": _markdown(cal, summary, out),
            "calibration.json": json.dumps(summary, indent=1) + "\n",
        }
        for name, text in texts.items():
            _, fh = files.new(name)
            with fh:
                fh.write(text)
        if plot:
            tmp, fh = files.new("calibration.png")
            fh.close()
            _plot(cal, tmp)
        _, fh = config_files.new(out.name)  # the config last
        with fh:
            fh.write(head + dump_config(cal.config))
        files.commit()
        config_files.commit()
    except BaseException:
        files.discard()
        config_files.discard()
        raise
    return summary
