"""Setting each sensor's constants from a recording of normal operation (issue: calibrate).

The paper ends: "Many parameters are set manually according to the sensor, so automatic
setting ... is needed." :func:`calibrate` sets them so that normal operation rates every
sensor at 0.5 or above (no danger) except at a chosen false-alarm rate ``alpha`` per
action, and departures beyond what normal operation shows fall below 0.5. ``alpha`` is
split evenly over the (sensor, indicator) tests that can fire (Bonferroni), and each
test's threshold is the upper quantile of its per-action maximum at that rate
(:func:`sgreward.calibration._tail.upper_quantile`: empirical, or a generalized Pareto
tail beyond the data):

* **magnitude** (Eq. 1): ``E_M < 0.5`` exactly when the action's running mean ``mu``
  (Eq. 2) exceeds ``(max + delta) / 2``. With ``delta0`` the normal level ``m`` (the
  threshold then stays near it, Eq. 3), ``max = 2 theta - delta_low`` puts that crossing
  at ``theta`` or above it, where ``theta`` is the quantile of the per-action maximum of
  ``mu`` and ``delta_low`` the lowest threshold Eq. 3 reaches over the normal data.
  ``N`` sets the sigmoid's width: ``E_M(m) = 1 - p`` and ``E_M(max) = p`` for the test's
  rate ``p``.
* **predictability** (Eq. 4): ``E_P < 0.5`` exactly when the prediction error ``D``
  (Eq. 5, of the predictor fitted as SGR fits it, Eqs. 5-6) exceeds ``sqrt(S ln 2)``; ``S``
  puts that at the quantile of the per-action maximum of ``D``.
* **time with no input** (Eq. 7): ``E_T < 0.5`` exactly when the counter ``d`` (Eq. 8)
  exceeds ``k ln 2``; ``k`` puts that one zero input past the longest zero run normal
  operation shows (or its tail quantile, if larger). A sensor whose normal inputs are
  mostly 0 (a bump switch) is *silent*: the indicator is switched off (``k`` at its bound)
  rather than let ``d`` grow into a false alarm, as the paper's own collision sensor does.
* ``min`` and ``max`` come from the data unless given: ``min = min(0, smallest input)``
  (so that a silent input of 0 stays visible to Eq. 7), ``max`` as above. A given range
  (the sensor's physical one) is kept, except that ``max`` is raised where Eq. 1 needs a
  higher crossing than ``(max + m) / 2`` to keep its rate (readings never reach the
  raised part, so nothing is clipped that was not before).

Small logs (beyond the paper's text, which sets no constant from data): a log with too few
actions for a test's rate (:func:`sgreward.calibration._tail.min_samples`) is refused with
``small_log="refuse"``; by default (``"bound"``) the test gets the conservative empirical
bound (method ``"bound"``), and the report says what the log can and cannot show
(:func:`sgreward.calibration.report.support`): a rate of 0 in sample on ``n`` actions only
says the rate is below ``3 / n`` (95%), and a bound or capped threshold's own rate is
unknown below ``1 / n``.
:attr:`Calibration.blocks` is the rate the log supports out of sample, the tests on time
blocks held out in turn (:mod:`sgreward.calibration._blocks`): stated before any evaluation,
for a machine whose later normal operation drifts from the log.

Thresholds the data cannot support are capped (:func:`sgreward.calibration._tail.tail_quantile`):
where a fitted tail puts a test's threshold beyond the empirical bound, the bound is used
instead and the test's method is ``"capped"`` (:attr:`SensorCalibration.methods`), so that
no test is silently switched off by an extrapolation.

The warm-up: until a sensor's history holds ``H`` inputs (Eq. 5's history; one input for
the ``"last"`` predictor), its predictor has no full fit and its threshold has seen little
or nothing; :func:`warmup_actions` counts those leading actions, which ``sgreward evaluate``
marks ``warming_up`` and never counts as alarms, and the in-sample rate leaves them out.

Directions (beyond the paper): a sensor whose Eq. 1 also looks down (``direction =
"below"`` or ``"both"``, :class:`~sgreward.core.sensor.SensorSpec`) gets a second magnitude
test: ``theta_below``, the lower quantile of the per-action minimum of ``mu``, must lie at
or above the mirrored crossing ``(3 delta - max) / 2`` for every threshold Eq. 3 reaches,
so ``max >= 3 delta_high - 2 theta_below`` (for "both", the larger of the two maxima).
``directions="auto"`` gives "both" to a busy sensor whose normal readings have room below
them and "above" to one that sits at the floor of its range (a silent or constant sensor,
or one whose lowest reading holds at least :data:`FLOOR_SHARE` of its inputs, such as a
switch at 0 or a clipped force).

The steps live beside this module: the per-action statistics under the equations and
their tails in :mod:`sgreward.calibration._maxima`, the choice of each threshold and
constant in :mod:`sgreward.calibration._thresholds`; :func:`fit_calibration` runs them.

What SGR cannot see, whatever the constants: a sensor stuck at a normal non-zero value
(perfectly predictable, normal in magnitude, never 0), and, with the paper's Eq. 1
(``"above"``), a fall of the level.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from sgreward._types import FloatArray
from sgreward._validation import check_choice, check_number
from sgreward.calibration._blocks import BlockEstimate, block_estimate, statistics
from sgreward.calibration._maxima import errors_and_zeros, measure
from sgreward.calibration._tail import TailEstimate, TailFit
from sgreward.calibration._thresholds import (
    DIRECTION_CHOICES,
    Level,
    choose_predictors,
    classify,
    finish_specs,
    magnitude_spec,
)
from sgreward.calibration._thresholds import FLOOR_SHARE as FLOOR_SHARE
from sgreward.config import SGRConfig, paper_config
from sgreward.core.generator import RewardGenerator
from sgreward.core.inputs import real_array
from sgreward.core.predictors import PREDICTORS
from sgreward.core.sensor import SensorSpec
from sgreward.errors import ConfigError, SensorInputError
from sgreward.replay.actions import warming_up

__all__ = [
    "INDICATORS",
    "Calibration",
    "SensorCalibration",
    "calibrate",
    "fit_calibration",
    "warming_up",
    "warmup_actions",
]

#: The indicators a calibration sets, in the order of the rates it reports.
INDICATORS = ("magnitude", "predictability", "no_input")
#: What ``small_log`` may be: a too short log's tests at the conservative bound, or refused.
SMALL_LOG_CHOICES = ("bound", "refuse")


@dataclass(frozen=True)
class SensorCalibration:
    """What the calibration found and set for one sensor.

    Attributes:
        name: The sensor.
        kind: ``"busy"`` (rarely 0), ``"silent"`` (mostly 0: Eq. 7 switched off) or
            ``"constant"`` (one value throughout; its range must be given).
        level: ``m``, the mean normal input (``delta0``).
        theta: The running mean above which Eq. 1 indicates danger.
        error: The prediction error above which Eq. 4 indicates danger.
        zeros: The zero count above which Eq. 7 indicates danger (inf when off).
        rate: The rate each test was set to (:data:`INDICATORS`; 0 for a test that is off).
        measured: The share of the normal actions each test fired on, in sample.
        maxima: Per-action maxima of ``mu``, ``D`` and ``d`` (for the report's plot).
        replaced: The error above which the SVR's Eq. 4 would have fired, where the linear
            predictor replaced it (``choose_predictor``); else ``None``.
        tails: How each test's threshold was found (:data:`INDICATORS` order;
            ``None`` for a test that is off).
        warmup: Leading normal actions during which the sensor was warming up
            (:func:`warmup_actions`).
    """

    name: str
    kind: str
    level: float
    theta: float
    error: float
    zeros: float
    rate: tuple[float, float, float]
    measured: tuple[float, float, float]
    maxima: tuple[FloatArray, FloatArray, FloatArray]
    replaced: float | None = None
    tails: tuple[TailEstimate | None, TailEstimate | None, TailEstimate | None] = (
        None,
        None,
        None,
    )
    warmup: int = 0
    direction: str = "above"
    theta_below: float | None = None
    tail_below: TailEstimate | None = None
    mu_min: FloatArray | None = None
    direction_reason: str = ""

    @property
    def methods(self) -> dict[str, str]:
        """Per test, how its threshold was found: empirical, gpd, capped, or off."""
        out = {
            name: "off" if tail is None else tail.method
            for name, tail in zip(INDICATORS, self.tails, strict=True)
        }
        if self.direction == "below":
            out["magnitude"] = "off"
        if self.tail_below is not None:
            out["magnitude_below"] = self.tail_below.method
        return out

    @property
    def capped(self) -> list[str]:
        """The tests whose fitted threshold was capped at the empirical bound."""
        return [name for name, method in self.methods.items() if method == "capped"]


@dataclass(frozen=True)
class Calibration:
    """A calibration: the config, and per sensor what was found and how often it fires.

    Attributes:
        config: The calibrated SGR config.
        sensors: One :class:`SensorCalibration` per sensor.
        false_alarm: The requested rate per action, over all sensors and indicators.
        n_actions: Actions of normal operation used.
        measured: The share of those actions on which any sensor indicated danger, the
            warm-up actions left out.
        warmup: Leading actions during which some sensor was warming up.
        warmup_alarms: Of those, how many indicated danger (never counted as alarms).
        blocks: The rate the log supports out of sample (time blocks held out in turn,
            :mod:`sgreward.calibration._blocks`), or None if it is too short to say.
        generator: The generator as it stands after the log (thresholds, histories and
            fits learned): ``sgreward calibrate --state`` saves it for ``evaluate``.
    """

    config: SGRConfig
    sensors: tuple[SensorCalibration, ...]
    false_alarm: float
    n_actions: int
    measured: float
    warmup: int = 0
    warmup_alarms: int = 0
    blocks: BlockEstimate | None = None
    generator: RewardGenerator | None = field(default=None, compare=False, repr=False)

    @property
    def tests(self) -> int:
        """The (sensor, indicator) tests that share the rate (Bonferroni)."""
        return sum(1 for s in self.sensors for rate in s.rate if rate > 0) + sum(
            1 for s in self.sensors if s.direction == "both"
        )

    @property
    def capped(self) -> list[tuple[str, str]]:
        """``(sensor, test)`` of every threshold capped at its empirical bound."""
        return [(s.name, test) for s in self.sensors for test in s.capped]


def _blocks(
    normal: FloatArray | Iterable[FloatArray], n_sensors: int, inputs_per_action: int | None
) -> list[FloatArray]:
    if isinstance(normal, np.ndarray) or (
        isinstance(normal, list | tuple) and normal and not isinstance(normal[0], np.ndarray)
    ):
        data = real_array(normal, "normal", None)
        if data.ndim != 2 or data.shape[1] != n_sensors:
            raise SensorInputError(
                f"normal must have shape (n_inputs, {n_sensors}), got {data.shape}"
            )
        if inputs_per_action is None:
            raise ConfigError(
                "calibrate: give inputs_per_action to split a single block into actions",
                field="inputs_per_action",
            )
        n = data.shape[0] // inputs_per_action
        blocks = [data[k * inputs_per_action : (k + 1) * inputs_per_action] for k in range(n)]
    else:
        blocks = [real_array(b, "normal block", None) for b in normal]
    for k, block in enumerate(blocks):
        if block.ndim != 2 or block.shape[1] != n_sensors or block.shape[0] == 0:
            raise SensorInputError(
                f"normal action {k} has shape {block.shape}, expected (n_inputs, {n_sensors})"
            )
        if not np.isfinite(block).all():
            row, col = (int(i) for i in np.argwhere(~np.isfinite(block))[0])
            raise SensorInputError(
                f"normal action {k}, input {row}, column {col} is not finite; drop such "
                "rows first (sgreward calibrate --skip-bad does)",
                index=row,
            )
    if not blocks:
        raise SensorInputError("normal holds no action")
    return blocks


def warmup_actions(lengths: Iterable[int], spec: SensorSpec) -> int:
    """How many leading actions of these lengths (inputs each) a sensor warms up for."""
    seen = count = 0
    for n in lengths:
        if not warming_up(spec, seen):
            break
        count += 1
        seen += int(n)
    return count


def _spec_for(item: str | SensorSpec) -> tuple[str, SensorSpec | None]:
    if isinstance(item, SensorSpec):
        return item.name, item
    if isinstance(item, str) and item.strip():
        return item, None
    raise ConfigError(f"calibrate: a sensor must be a name or a SensorSpec, got {item!r}")


def _phases(progress: Callable[[str], None] | None, n: int, actions: int) -> Callable[[str], None]:
    """A reporter of finished phases: ``[elapsed] calibrate (N sensors, M actions): phase``."""
    start = time.perf_counter()

    def say(phase: str) -> None:
        if progress is not None:
            elapsed = time.perf_counter() - start
            progress(f"[{elapsed:6.1f} s] {n} sensors, {actions} actions: {phase}")

    return say


def fit_calibration(
    normal: FloatArray | Iterable[FloatArray],
    sensors: Sequence[str | SensorSpec],
    false_alarm: float = 1e-3,
    inputs_per_action: int | None = None,
    base: SGRConfig | None = None,
    choose_predictor: bool = True,
    directions: str | None = None,
    progress: Callable[[str], None] | None = None,
    small_log: str = "bound",
    fast_tails: bool = False,
) -> Calibration:
    """Calibrate every sensor from normal operation; see the module docstring.

    Args:
        normal: Normal operation: one block ``(n_inputs, n_sensors)`` (with
            ``inputs_per_action``) or an iterable of action blocks ``(n_k, n_sensors)``,
            columns in the order of ``sensors``.
        sensors: A name per column, or a :class:`SensorSpec` whose ``min`` and ``max`` (the
            sensor's physical range) are kept and whose other constants are set.
        false_alarm: The rate per action at which normal operation may indicate danger,
            over all sensors and indicators, in (0, 0.5].
        inputs_per_action: Inputs per action, to split a single block.
        base: Where ``gamma_e``, the integration, ``beta``, ``gamma_t`` and the predictor
            come from (default: the paper's config): a sensor's own, if ``base`` has a
            sensor of that name, else those of its first sensor.
        choose_predictor: Where a sensor's predictor is the SVR, also fit the linear AR
            predictor (Eq. 5's window and history) on the same log, and keep whichever
            has the narrower tail of normal prediction errors (the smaller ``D_q``, so
            that Eq. 4 sees more of an anomaly): the RBF SVR extrapolates badly along a
            drift and fits white noise, where the linear AR does neither.
        directions: Eq. 1's direction for every sensor (``"above"``, ``"below"``,
            ``"both"``), or ``"auto"`` (see the module docstring); ``None``: each sensor's
            own (a given SensorSpec's, else ``base``'s sensor of that name, else "above").
        progress: Called with one line as each phase finishes (the command line prints
            them: a long log takes minutes).
        small_log: Where the log has too few actions for a test's rate: ``"bound"`` (the
            conservative empirical bound,
            :func:`sgreward.calibration.report.support` says what that means) or
            ``"refuse"``.
        fast_tails: Fit the generalized Pareto tails by the profile likelihood
            (:func:`sgreward.calibration._tail.gpd_fit`, the same maximum found in about
            1/50 of the time) instead of scipy's generic fit.

    Raises:
        ConfigError: On too little data for the rate (``small_log="refuse"``, or fewer
            than 20 actions), a constant sensor without a given range, or a bad argument.
        SensorInputError: On malformed or non-finite normal data.
    """
    alpha = check_number("calibrate", "false_alarm", false_alarm, gt=0, le=0.5)
    check_choice("calibrate", "directions", directions, DIRECTION_CHOICES, optional=True)
    check_choice("calibrate", "small_log", small_log, SMALL_LOG_CHOICES)
    cons = TailFit(small_log == "bound", bool(fast_tails))
    base = paper_config() if base is None else base
    templates = {spec.name: spec for spec in base.sensors}
    named = [_spec_for(s) for s in sensors]
    if not named:
        raise ConfigError("calibrate: name at least one sensor", field="sensors")
    blocks = _blocks(normal, len(named), inputs_per_action)
    data = np.concatenate(blocks)
    say = _phases(progress, len(named), len(blocks))
    kinds, chosen, tests = classify(named, data, directions, templates)
    p = alpha / tests  # Bonferroni: each test's share of the rate
    levels = [
        magnitude_spec(blocks, data, j, item, templates, base, chosen[j][0], p, cons)
        for j, item in enumerate(named)
    ]
    specs = [lv.spec for lv in levels]
    say("magnitude thresholds (Eq. 1)")
    err_max, zero_max = errors_and_zeros(blocks, specs, base)
    say("prediction errors and zero runs over the log (Eqs. 4, 8)")
    error_tails = [
        cons.quantile(e, p, f"prediction error of {spec.name!r}")
        for spec, e in zip(specs, err_max, strict=True)
    ]
    replaced: list[float | None] = [None] * len(specs)
    if choose_predictor:
        specs, err_max, error_tails, replaced = choose_predictors(
            blocks, specs, err_max, error_tails, p, base, cons
        )
        say("the predictor of each SVR sensor chosen (SVR or linear AR)")
    errors = [t.value for t in error_tails]
    final, errors, zeros, zero_tails = finish_specs(specs, kinds, errors, zero_max, p, cons)
    config = base.replace(sensors=tuple(final), source=None)
    lengths = [block.shape[0] for block in blocks]
    warmups = [warmup_actions(lengths, spec) for spec in config.sensors]
    warmup = max(warmups)
    measured, any_rate, warmup_alarms, warmed = measure(blocks, config, warmup)
    say("false-alarm rates measured on the log")
    out = tuple(
        _sensor_result(
            levels[j],
            kinds[j],
            chosen[j],
            (errors[j], zeros[j]),
            (p, measured[j], warmups[j]),
            (err_max[j], zero_max[j]),
            (error_tails[j], zero_tails[j]),
            replaced[j],
        )
        for j in range(len(final))
    )
    estimate = block_estimate(statistics(out), p, warmup)
    return Calibration(
        config, out, alpha, len(blocks), any_rate, warmup, warmup_alarms, estimate, warmed
    )


def _sensor_result(
    level: Level,
    kind: str,
    chosen: tuple[str, str],
    thresholds: tuple[float, float],
    rates: tuple[float, tuple[float, float, float], int],
    maxima: tuple[FloatArray, FloatArray],
    tails: tuple[TailEstimate, TailEstimate | None],
    replaced: float | None,
) -> SensorCalibration:
    """One sensor's :class:`SensorCalibration` from the steps of :func:`fit_calibration`.

    Args:
        level: Eq. 1's constants and the running mean's tails (Eqs. 1-3).
        kind: busy, silent or constant.
        chosen: Eq. 1's direction and why.
        thresholds: The error (Eq. 4) and zero-count (Eq. 7) thresholds.
        rates: The rate per test, the in-sample rates, the warm-up actions.
        maxima: Per-action maxima of the prediction error and the zero count.
        tails: How the error and zero-count thresholds were found.
        replaced: The SVR's error threshold where the linear predictor replaced it.
    """
    direction, reason = chosen
    p, measured, warmup = rates
    error, zeros = thresholds
    below = direction != "above"
    return SensorCalibration(
        level.spec.name,
        kind,
        level.level,
        level.theta,
        error,
        zeros,
        (p, p, p if kind == "busy" else 0.0),
        measured,
        (level.maxima, *maxima),
        replaced,
        (level.tail, *tails),
        warmup,
        direction,
        level.crossing_below if below else None,
        level.lower if below else None,
        level.minima,
        reason,
    )


def calibrate(
    normal: FloatArray | Iterable[FloatArray],
    sensors: Sequence[str | SensorSpec],
    false_alarm: float = 1e-3,
    inputs_per_action: int | None = None,
    base: SGRConfig | None = None,
    choose_predictor: bool = True,
    directions: str | None = None,
    predictor: str = "auto",
    small_log: str = "bound",
    fast_tails: bool = False,
) -> SGRConfig:
    """The SGR config :func:`fit_calibration` sets from normal operation.

    The arguments are :func:`fit_calibration`'s, and ``predictor``: ``"auto"`` takes the
    linear predictor where an action is one input (an RL step: the SVR, refit at every
    action, costs several times the simulator's step there, and its calibration about
    five times the linear one's), else ``base``'s; ``"svr"``, ``"linear"`` or ``"last"``
    sets every sensor's.
    """
    kind = check_choice("calibrate", "predictor", predictor, ("auto", *PREDICTORS))
    if kind == "auto" and inputs_per_action == 1:
        kind = "linear"
    if kind != "auto":
        base = (base or paper_config()).with_predictor(kind=kind)
    cal = fit_calibration(
        normal, sensors, false_alarm, inputs_per_action, base, choose_predictor, directions,
        small_log=small_log, fast_tails=fast_tails,
    )  # fmt: skip
    return cal.config
