"""The thresholds of a calibration: from per-action statistics to each sensor's constants.

The steps of :func:`sgreward.calibration.fit.fit_calibration` (the arithmetic is its
module docstring's):

* :func:`classify`: each sensor's kind (busy, silent, constant), Eq. 1's direction
  (:func:`_direction`, ``directions="auto"`` included) and the number of tests that share
  the false-alarm rate (Bonferroni);
* :func:`magnitude_spec`: Eq. 1's constants (``min``, ``max``, ``N``, ``delta0``) against
  the tails of the running mean (Eqs. 1-3), a given range kept and widened upwards if
  the rate needs it;
* :func:`choose_predictors`: where the SVR predicts, the linear AR predictor instead if
  its tail of normal prediction errors (Eq. 5) is narrower;
* :func:`finish_specs`: Eq. 4's ``S`` and Eq. 7's ``k`` from the tails of the prediction
  errors and the zero runs (Eq. 8), Eq. 7 off for a silent or constant sensor.

The statistics themselves are :mod:`sgreward.calibration._maxima`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sgreward._types import FloatArray
from sgreward.calibration._maxima import errors_and_zeros, magnitude_maxima
from sgreward.calibration._tail import DEFAULT_TAILS, TailEstimate, TailFit
from sgreward.config import SGRConfig
from sgreward.core.sensor import DIRECTIONS, SensorSpec
from sgreward.errors import ConfigError

_LN2 = math.log(2.0)
_K_OFF = 1e15  # SensorSpec's bound: E_T < 0.5 only after ~7e14 zero inputs in a row
#: ``directions="auto"``: a sensor whose lowest normal reading holds at least this share of
#: its inputs sits at the floor of its range, and keeps Eq. 1 upwards only.
FLOOR_SHARE = 0.01
#: What ``directions`` may be: a direction for every sensor, or "auto".
DIRECTION_CHOICES = (*DIRECTIONS, "auto")


def classify(
    named: Sequence[tuple[str, SensorSpec | None]],
    data: FloatArray,
    directions: str | None,
    templates: dict[str, SensorSpec],
) -> tuple[list[str], list[tuple[str, str]], int]:
    """Each sensor's kind and Eq. 1's direction (and why), and the number of tests.

    A busy sensor has three tests (Eqs. 1, 4, 7), a silent or constant one two (Eq. 7 is
    off); Eq. 1 in both directions is one more.

    Raises:
        ConfigError: If a sensor is constant in the normal data and its range not given.
    """
    kinds, tests = [], 0
    chosen: list[tuple[str, str]] = []
    for j, (name, given) in enumerate(named):
        column = data[:, j]
        if column.min() == column.max() and given is None:
            raise ConfigError(
                f"sensor {name!r} is constant ({float(column[0])!r}) in the normal data: give its "
                "range as SensorSpec(name, min, max) (in a config: [[sensor]] min and max), "
                "or leave it out",
                field="sensors",
            )
        kind = "constant" if column.min() == column.max() else (
            "silent" if np.mean(column == 0.0) >= 0.5 else "busy"
        )  # fmt: skip
        kinds.append(kind)
        direction, reason = _direction(directions, name, given, templates, kind, column)
        chosen.append((direction, reason))
        tests += (3 if kind == "busy" else 2) + (direction == "both")
    return kinds, chosen, tests


@dataclass(frozen=True)
class Level:
    """Eq. 1's constants for one sensor (:func:`magnitude_spec`).

    Attributes:
        spec: The sensor with Eq. 1's constants set (``S`` and ``k`` still placeholders).
        level: ``m`` (``delta0``), within the given range if one was given.
        theta: The running mean above which Eq. 1 indicates danger.
        maxima: Per-action maxima of ``mu``.
        tail: How ``theta`` was found.
        lower: How ``theta_below`` was found.
        minima: Per-action minima of ``mu``.
        crossing_below: The mirrored crossing ``(3 m - max) / 2``.
    """

    spec: SensorSpec
    level: float
    theta: float
    maxima: FloatArray
    tail: TailEstimate
    lower: TailEstimate
    minima: FloatArray
    crossing_below: float


def magnitude_spec(
    blocks: list[FloatArray],
    data: FloatArray,
    j: int,
    named: tuple[str, SensorSpec | None],
    templates: dict[str, SensorSpec],
    base: SGRConfig,
    direction: str,
    p: float,
    tails: TailFit = DEFAULT_TAILS,
) -> Level:
    """Sensor ``j``'s range and Eq. 1's constants at the test rate ``p`` (Eqs. 1-3).

    ``max = 2 theta - delta_low`` puts Eq. 1's crossing at ``theta`` or above it (below:
    ``max >= 3 delta_high - 2 theta_below``; both: the larger), and ``N`` gives
    ``E_M(m) = 1 - p`` and ``E_M(max) = p``; a given range is kept, ``max`` raised if
    needed; ``tails``: how the tails are fitted (a log too short for ``p`` may get the
    empirical bound, :class:`~sgreward.calibration._tail.TailFit`).
    """
    name, given = named
    template = templates.get(name, base.sensors[0])
    mag = magnitude_maxima(blocks, j, p, name, template.beta, tails)
    level, theta_tail, delta_low, mu_max = mag.level, mag.upper, mag.delta_low, mag.maxima
    theta = theta_tail.value
    low = float(min(0.0, data[:, j].min()))
    needed = 2.0 * theta - delta_low  # Eq. 1 upwards
    if direction != "above":  # the mirrored crossing below theta_below
        below = 3.0 * mag.delta_high - 2.0 * mag.lower.value
        needed = below if direction == "below" else max(needed, below)
    if given is not None:  # the given range, widened upwards if the rate needs it
        lo, hi = given.min, max(given.max, needed)
        level = float(min(max(level, lo), hi - 1e-12 * (hi - lo)))
        theta = (hi + level) / 2.0
    else:
        hi = max(needed, theta + 1e-9 * max(abs(theta), 1.0))
        lo = low if low < level else level - (hi - level)
    n = 1.0 / (2.0 * math.log((1.0 - p) / p))
    predictor = given.predictor if given is not None else template.predictor
    spec = SensorSpec(
        name,
        lo,
        hi,
        n=n,
        delta0=level,
        beta=template.beta,
        s=1e30,
        k=1e6,
        gamma_t=template.gamma_t,
        # max is Eq. 1's parameter here, not a bound: readings above it keep their
        # size for Eq. 4 (a spike), unless the template refuses them
        out_of_range="error" if template.out_of_range == "error" else "keep",
        predictor=predictor,
        direction=direction,  # type: ignore[arg-type]
        topic=_source(given, templates.get(name), "topic"),
        field=_source(given, templates.get(name), "field"),
    )
    crossing_below = (3.0 * level - hi) / 2.0
    return Level(spec, level, theta, mu_max, theta_tail, mag.lower, mag.minima, crossing_below)


def choose_predictors(
    blocks: list[FloatArray],
    specs: list[SensorSpec],
    err_max: list[FloatArray],
    error_tails: list[TailEstimate],
    p: float,
    base: SGRConfig,
    tails: TailFit = DEFAULT_TAILS,
) -> tuple[list[SensorSpec], list[FloatArray], list[TailEstimate], list[float | None]]:
    """Where a sensor's predictor is the SVR, the linear AR one if its error tail is narrower.

    Both are fitted as SGR fits them (Eqs. 5-6) on the same actions, the SVR sensors
    alone (each sensor's predictions are its own).

    Returns:
        The specs, per-action error maxima and error tails, each sensor's chosen; and per
        sensor the error threshold the SVR would have had where it was replaced, else None.
    """
    specs, err_max, error_tails = list(specs), list(err_max), list(error_tails)
    replaced: list[float | None] = [None] * len(specs)
    svr = [j for j, spec in enumerate(specs) if spec.predictor.kind == "svr"]
    if not svr:
        return specs, err_max, error_tails, replaced
    linear = [
        dataclasses.replace(
            specs[j], predictor=dataclasses.replace(specs[j].predictor, kind="linear")
        )
        for j in svr
    ]
    err_linear, _ = errors_and_zeros([block[:, svr] for block in blocks], linear, base)
    for j, spec_linear, err in zip(svr, linear, err_linear, strict=True):
        linear_tail = tails.quantile(err, p, f"prediction error of {specs[j].name!r}")
        if linear_tail.value < error_tails[j].value:
            replaced[j] = error_tails[j].value
            specs[j], err_max[j], error_tails[j] = spec_linear, err, linear_tail
    return specs, err_max, error_tails, replaced


def finish_specs(
    specs: list[SensorSpec],
    kinds: list[str],
    errors: list[float],
    zero_max: list[FloatArray],
    p: float,
    tails: TailFit = DEFAULT_TAILS,
) -> tuple[list[SensorSpec], list[float], list[float], list[TailEstimate | None]]:
    """Eq. 4's ``S`` and Eq. 7's ``k`` of every sensor.

    ``S = D_q^2 / ln 2`` puts ``E_P < 0.5`` (Eq. 4) at the error threshold ``D_q``;
    ``k = (z + 1) / ln 2`` puts ``E_T < 0.5`` (Eq. 7) one zero input past ``z``, the
    longest zero run seen or its tail quantile if larger; a silent or constant sensor's
    Eq. 7 is off (``k`` at its bound).

    Returns:
        The final specs, and per sensor the error and zero-count thresholds and the
        zero runs' tail (None where Eq. 7 is off).
    """
    final: list[SensorSpec] = []
    thresholds: list[float] = []
    zero_counts: list[float] = []
    zero_tails: list[TailEstimate | None] = []
    for j, spec in enumerate(specs):
        span = spec.max - spec.min
        error = max(errors[j], 1e-6 * span)
        if kinds[j] == "busy":
            zero_tail = tails.quantile(zero_max[j], p, f"zero runs of {spec.name!r}")
            zeros = max(zero_tail.value, float(zero_max[j].max())) + 1.0
            k = zeros / _LN2
            zero_tails.append(zero_tail)
        else:
            zeros, k = math.inf, _K_OFF
            zero_tails.append(None)
        s = min(error * error / _LN2, 1e30)
        final.append(dataclasses.replace(spec, s=s, k=min(k, _K_OFF)))
        thresholds.append(error)
        zero_counts.append(zeros)
    return final, thresholds, zero_counts, zero_tails


def _source(given: SensorSpec | None, template: SensorSpec | None, key: str) -> str | None:
    """A sensor's ``topic`` or ``field``: the given spec's, else its namesake's in ``base``."""
    for spec in (given, template):
        value = None if spec is None else getattr(spec, key)
        if value is not None:
            return str(value)
    return None


def _direction(
    directions: str | None,
    name: str,
    given: SensorSpec | None,
    templates: dict[str, SensorSpec],
    kind: str,
    column: FloatArray,
) -> tuple[str, str]:
    """Eq. 1's direction for a sensor, and why (for the report)."""
    if directions is None:
        own = given if given is not None and given.direction != "above" else templates.get(name)
        return (own.direction if own is not None else "above"), "the sensor's own"
    if directions != "auto":
        return directions, "as asked"
    if kind != "busy":
        return "above", f"{kind}: its readings sit at the floor of its range"
    share = float(np.mean(column == column.min()))
    if share >= FLOOR_SHARE:
        return "above", (
            f"{share:.1%} of its readings sit at its lowest value, {float(column.min()):.6g} "
            "(the floor of its range)"
        )
    return "both", "its normal readings have room below them"
