"""What rate a log of normal operation supports: the tests on time blocks held out in turn.

A calibration's in-sample rate (:attr:`~sgreward.calibration.fit.Calibration.measured`)
is measured on the actions its thresholds were set from, and a real machine drifts: the
same thresholds fire more often on its later normal operation (SKAB: a temperature that
leaves its first minutes' range). Before any evaluation, :func:`block_estimate` says what
rate the log itself supports out of sample. The normal actions after the warm-up are cut
into :data:`BLOCKS` contiguous time blocks; each block is held out in turn, every test's
threshold is set again from the other blocks' per-action statistics at the same rate and
in the way the calibration set it (:func:`~sgreward.calibration._tail.tail_quantile`: a
conservative bound where the calibration had too few actions, else the empirical quantile
or a generalized Pareto tail, fitted by the profile likelihood, from as few as
:data:`~sgreward.calibration._tail.MIN_BOUND_ACTIONS` actions), and the held-out
block's actions on which some test's statistic passes its threshold are counted:

* magnitude (Eq. 1): the per-action maximum of the running mean ``mu`` (Eq. 2) against
  the upper quantile (and the minimum against the lower one where Eq. 1 looks below);
* predictability (Eq. 4): the per-action maximum of the prediction error ``D`` (Eq. 5);
* no input (Eq. 7): the longest zero run (Eq. 8), for a busy sensor.

This compares each statistic with its threshold, as the calibration sets the constants
(Eq. 1's crossing at the threshold, ``E_P = 0.5`` at the error threshold), without
running the generator again: Eq. 3's adaptation of the threshold is left out. The
estimate is the mean over the held-out blocks and the worst block's rate; the worst is
the statement to hold a calibration to (SKAB, 34 files, 400 rows each: the realized rate
on each file's later normal operation lay between 0.6 and 0.75 of the worst block's,
averaged over the files, at every setting tried; the mean fell short by up to 2.9x where
the thresholds were the conservative bound).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sgreward._types import FloatArray
from sgreward.calibration._tail import MIN_BOUND_ACTIONS, tail_quantile

__all__ = ["BLOCKS", "BlockEstimate", "block_estimate", "statistics"]

#: Contiguous time blocks the normal log is cut into.
BLOCKS = 4


@dataclass(frozen=True)
class BlockEstimate:
    """The false-alarm rate of a calibration's tests on each time block held out.

    Attributes:
        rates: Per block (in time order), the share of its actions on which some test
            passed the threshold set from the other blocks.
        actions: Actions per block.
        rate: The stated rate: the mean of ``rates`` weighted by ``actions``.
        worst: The largest of ``rates``.
    """

    rates: tuple[float, ...]
    actions: tuple[int, ...]
    rate: float
    worst: float


def block_estimate(
    statistics: Sequence[tuple[FloatArray, str]],
    rate: float,
    warmup: int = 0,
    blocks: int = BLOCKS,
) -> BlockEstimate | None:
    """The rate the tests show on time blocks held out in turn (see the module docstring).

    Args:
        statistics: Per test, its statistic per normal action, oriented so that the test
            fires above its threshold (the running mean's minima negated for Eq. 1 below),
            and how the calibration set its threshold (``"bound"``: conservatively).
        rate: Each test's rate (the Bonferroni share of the requested false-alarm rate).
        warmup: Leading actions left out (the calibration's warm-up).
        blocks: Number of contiguous time blocks.

    Returns:
        The estimate, or None if the other blocks would hold fewer than
        :data:`~sgreward.calibration._tail.MIN_BOUND_ACTIONS` actions (or no test is given).
    """
    if not statistics:
        return None
    n = statistics[0][0].shape[0]
    index = np.arange(warmup, n)
    parts = [part for part in np.array_split(index, blocks) if part.size]
    if len(parts) < 2 or min(index.size - part.size for part in parts) < MIN_BOUND_ACTIONS:
        return None
    rates, sizes = [], []
    for part in parts:
        held = np.zeros(n, dtype=bool)
        held[part] = True
        others = ~held
        others[:warmup] = False
        fired = np.zeros(part.size, dtype=bool)
        for stat, method in statistics:
            tail = tail_quantile(
                stat[others],
                rate,
                "statistic",
                conservative=True,
                fast=True,
                least=None if method == "bound" else MIN_BOUND_ACTIONS,
            )
            threshold = tail.value
            fired |= stat[part] > threshold
        rates.append(float(fired.mean()))
        sizes.append(int(part.size))
    mean = float(np.average(rates, weights=sizes))
    return BlockEstimate(tuple(rates), tuple(sizes), mean, max(rates))


class _Calibrated(Protocol):
    """What :func:`statistics` reads of a :class:`sgreward.calibration.fit.SensorCalibration`."""

    @property
    def kind(self) -> str: ...
    @property
    def maxima(self) -> tuple[FloatArray, FloatArray, FloatArray]: ...
    @property
    def methods(self) -> Mapping[str, str]: ...
    @property
    def direction(self) -> str: ...
    @property
    def mu_min(self) -> FloatArray | None: ...


def statistics(sensors: Sequence[_Calibrated]) -> list[tuple[FloatArray, str]]:
    """Per test that can fire, its per-action statistic (oriented to fire above), its method."""
    out: list[tuple[FloatArray, str]] = []
    for s in sensors:
        mu, err, zeros = s.maxima
        methods = s.methods
        if s.direction != "below":
            out.append((mu, methods["magnitude"]))
        if s.direction != "above" and s.mu_min is not None:
            out.append((-s.mu_min, methods.get("magnitude_below", "bound")))
        out.append((err, methods["predictability"]))
        if s.kind == "busy":
            out.append((zeros, methods["no_input"]))
    return out
