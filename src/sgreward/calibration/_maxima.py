"""The per-action statistics of normal operation that the calibration sets thresholds on.

For every sensor and action of a recording of normal operation: the largest and smallest
running mean ``mu`` (Eq. 2) and the range of Eq. 3's threshold ``delta`` over them
(:func:`magnitude_maxima`, with the tails of both extremes from
:func:`sgreward.calibration._tail.tail_quantile`); the largest prediction error ``D``
(Eq. 5, the predictor fitted as SGR fits it, Eqs. 5-6) and the largest zero count ``d``
(Eq. 8) (:func:`errors_and_zeros`); and, once a config is set, the share of the actions on
which each indicator (Eqs. 1, 4 and 7) fires in sample (:func:`measure`).
:mod:`sgreward.calibration._thresholds` turns them into constants; the public fit is
:mod:`sgreward.calibration.fit`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy import signal

from sgreward._types import FloatArray
from sgreward.calibration._tail import DEFAULT_TAILS, TailEstimate, TailFit
from sgreward.config import SGRConfig
from sgreward.core.generator import RewardGenerator
from sgreward.core.sensor import SensorSpec


@dataclass(frozen=True)
class _Magnitude:
    """One sensor under Eqs. 1-3 over the normal actions (:func:`magnitude_maxima`).

    Attributes:
        level: ``m``, the mean normal input (``delta0``).
        upper: ``theta``, the tail quantile of the per-action maxima of ``mu``.
        lower: ``theta_below``, as a tail of ``-minima`` (its value: the threshold).
        delta_low: The lowest threshold Eq. 3 reaches (or ``m``).
        delta_high: The highest threshold Eq. 3 reaches (or ``m``).
        maxima: Per-action maxima of ``mu``.
        minima: Per-action minima of ``mu``.
    """

    level: float
    upper: TailEstimate  # theta: the quantile of the per-action maxima of mu
    lower: TailEstimate  # theta_below, as a tail of -minima (value: the threshold)
    delta_low: float
    delta_high: float
    maxima: FloatArray
    minima: FloatArray


def magnitude_maxima(
    blocks: list[FloatArray],
    j: int,
    p: float,
    name: str,
    beta: float,
    tails: TailFit = DEFAULT_TAILS,
) -> _Magnitude:
    """Column ``j`` under Eqs. 1-3: the level, both tails of ``mu``, ``delta``'s range.

    ``delta`` (Eq. 3) follows the running means from ``delta0 = m``; its lowest value
    lowers Eq. 1's crossing ``(max + delta) / 2`` most, so ``max`` is set against it (and
    its highest value raises the mirrored crossing ``(3 delta - max) / 2`` most).
    """
    maxima = np.empty(len(blocks))
    minima = np.empty(len(blocks))
    means = []
    for k, block in enumerate(blocks):
        x = block[:, j]
        running = np.cumsum(x) / np.arange(1, x.shape[0] + 1)
        maxima[k] = running.max()
        minima[k] = running.min()
        means.append(running)
    mu = np.concatenate(means)
    level = float(np.concatenate([b[:, j] for b in blocks]).mean())
    # delta_t = delta_{t-1} + beta (mu_t - delta_{t-1}), from delta0 = m (a linear filter)
    delta, _ = signal.lfilter([beta], [1.0, beta - 1.0], mu, zi=[(1.0 - beta) * level])
    theta = tails.quantile(maxima, p, f"running mean of {name!r}")
    flipped = tails.quantile(-minima, p, f"running mean of {name!r} (below)")
    lower = dataclasses.replace(
        flipped, value=-flipped.value, bound=-flipped.bound, largest=-flipped.largest,
        fitted=None if flipped.fitted is None else -flipped.fitted,
    )  # fmt: skip
    return _Magnitude(
        level,
        theta,
        lower,
        float(min(delta.min(), level)),
        float(max(delta.max(), level)),
        maxima,
        minima,
    )


def errors_and_zeros(
    blocks: list[FloatArray], specs: list[SensorSpec], base: SGRConfig
) -> tuple[list[FloatArray], list[FloatArray]]:
    """Per sensor and action: the largest prediction error and the largest zero count.

    The predictor is fitted exactly as SGR fits it (the generator runs over the actions,
    with traces); the zero counter is Eq. 8's ``d``, read back from ``E_T`` at ``k = 1e6``.
    """
    if not blocks:
        return [np.zeros(0) for _ in specs], [np.zeros(0) for _ in specs]
    gen = RewardGenerator(specs, base.integration_method(), base.gamma_e)
    predictions, no_input = [], []
    for block in blocks:
        trace = gen.evaluate_action(block, trace=True).trace
        assert trace is not None
        predictions.append(trace.prediction)
        no_input.append(trace.e_t)
    # every action's inputs at once, (n_inputs, n_sensors) rows; reduced per action below
    inputs = gen.check_block(np.concatenate(blocks))
    prediction, e_t = np.concatenate(predictions), np.concatenate(no_input)
    known = ~np.isnan(prediction)
    d_err = np.abs(np.where(known, inputs - np.where(known, prediction, 0.0), 0.0))
    d_zero = -1e6 * np.log(np.maximum(e_t, 1e-300))
    starts = np.cumsum([0] + [len(b) for b in blocks[:-1]])
    err_max, zero_max = (np.maximum.reduceat(x, starts, axis=0) for x in (d_err, d_zero))
    err = [np.ascontiguousarray(err_max[:, j]) for j in range(len(specs))]
    zeros = [np.ascontiguousarray(zero_max[:, j]) for j in range(len(specs))]
    return err, zeros


def measure(
    blocks: list[FloatArray], config: SGRConfig, warmup: int = 0
) -> tuple[list[tuple[float, float, float]], float, int, RewardGenerator]:
    """In sample: per sensor, the share of actions each indicator fired on; any sensor.

    The share of any sensor leaves the first ``warmup`` actions out; the third value is
    how many of those indicated danger; the fourth the generator as it stands after the
    log (thresholds, histories and fits learned: ``sgreward calibrate --state``).
    """
    gen = RewardGenerator.from_config(config)
    n = len(config.sensors)
    fired = np.zeros((n, 3))
    any_active = warmup_alarms = 0
    for a, block in enumerate(blocks):
        result = gen.evaluate_action(block, trace=True)
        trace = result.trace
        assert trace is not None
        fired[:, 0] += (trace.e_m < 0.5).any(axis=0)
        fired[:, 1] += (trace.e_p < 0.5).any(axis=0)
        fired[:, 2] += (trace.e_t < 0.5).any(axis=0)
        if a < warmup:
            warmup_alarms += bool(result.active.any())
        else:
            any_active += bool(result.active.any())
    rates = fired / len(blocks)
    counted = max(len(blocks) - warmup, 1)
    return (
        [tuple(float(v) for v in row) for row in rates],  # type: ignore[misc]
        any_active / counted,
        warmup_alarms,
        gen,
    )
