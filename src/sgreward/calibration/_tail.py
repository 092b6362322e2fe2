"""Upper quantiles of per-action maxima, extrapolated into the tail where data run out.

A false-alarm rate ``p`` per action needs the value that the per-action maximum of an
indicator's statistic exceeds with probability ``p`` (a running mean, a prediction error,
a zero run). Where the sample holds enough exceedances (``n p >= 10``) the empirical
quantile is used. Beyond that the tail is modelled by peaks over a threshold: the
exceedances of the largest 5% (at least 20) over their threshold ``u`` are fitted by a
generalized Pareto distribution (:data:`scipy.stats.genpareto`, maximum likelihood, location
0), whose quantile extrapolates (Pickands-Balkema-de Haan). The estimate is never below
the largest value seen.

A fitted tail can lie far beyond anything the data support: a heavy tail (shape > 0) at a
rate far below ``1 / n`` extrapolates to thresholds that no reading ever reaches, which
switches the test off without a word (seen on a real machine's log: a threshold of 832,469
on a sensor whose maximum was 15,164). :func:`tail_quantile` therefore caps the fitted
value at an empirical bound, the median of the maxima plus :data:`CAP_FACTOR` times the
largest maximum's distance from it, and says which method it used
(:class:`TailEstimate`: ``"empirical"``, ``"gpd"`` or ``"capped"``).

The fit is scipy's generic maximum likelihood (Nelder-Mead over shape and scale, about 50 ms
a fit). ``fast=True`` finds the same maximum by Grimshaw's profile likelihood (1993): with
``theta = shape / scale`` the shape's estimate is ``mean(log1p(theta x))`` and the profile
``-n (log(shape / theta) + shape + 1)`` is maximized over ``theta`` alone (a grid, then
Brent), shapes below -1 (where the likelihood is unbounded) left out: about 1 ms a fit,
quantiles within 1e-4 of scipy's on nine samples in ten (:mod:`sgreward.calibration._blocks`
and ``fit_calibration(fast_tails=True)`` use it).

A log too short for a rate (fewer than :func:`min_samples` maxima: at a rate of 1e-3 split
over 28 tests, 1,400 actions) is refused by default. With ``conservative=True`` it gets the
empirical bound itself instead (method ``"bound"``), at least :data:`MIN_BOUND_ACTIONS`
maxima: a threshold beyond every normal value seen by twice the largest one's distance
from the median, so the test fires less often than the rate asked (its own rate is not
known below ``1 / n``; the calibration's report says so).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

from sgreward._types import FloatArray
from sgreward.errors import ConfigError

__all__ = [
    "CAP_FACTOR",
    "DEFAULT_TAILS",
    "EMPIRICAL_EXCEEDANCES",
    "MIN_BOUND_ACTIONS",
    "MIN_EXPECTED",
    "TAIL_METHODS",
    "TailEstimate",
    "TailFit",
    "gpd_fit",
    "min_samples",
    "tail_quantile",
    "upper_quantile",
]

#: Expected exceedances above which the empirical quantile is used.
EMPIRICAL_EXCEEDANCES = 10
#: Fewest expected exceedances ``n p`` the tail model may extrapolate from.
MIN_EXPECTED = 0.05
#: A fitted tail quantile beyond ``median + CAP_FACTOR (max - median)`` of the maxima is
#: capped there: the data support no threshold that far out.
CAP_FACTOR = 3.0
#: How :func:`tail_quantile` found its value.
TAIL_METHODS: tuple[str, ...] = ("empirical", "gpd", "capped", "bound")
#: Fewest maxima the conservative bound is set from (``conservative=True``).
MIN_BOUND_ACTIONS = 20
_TAIL_SHARE = 0.05
_MIN_TAIL = 20


@dataclass(frozen=True)
class TailEstimate:
    """An upper quantile and how it was found.

    Attributes:
        value: The quantile used (capped, if ``method == "capped"``).
        method: ``"empirical"`` (enough exceedances in the data), ``"gpd"`` (a generalized
            Pareto tail beyond them), ``"capped"`` (the fitted tail lay beyond the
            empirical bound, ``value`` is that bound) or ``"bound"`` (too few maxima for
            the rate: the empirical bound, conservatively).
        fitted: The generalized Pareto quantile before any cap (``None`` if empirical;
            ``inf`` if the fit gave no finite quantile).
        bound: The empirical bound ``median + CAP_FACTOR (max - median)`` of the maxima.
        largest: The largest maximum seen.
    """

    value: float
    method: str
    fitted: float | None
    bound: float
    largest: float


@dataclass(frozen=True)
class TailFit:
    """How a calibration fits its tails (:func:`tail_quantile`'s options).

    Attributes:
        conservative: A log too short for the rate gets the empirical bound (``"bound"``).
        fast: Fit the GPD by the profile likelihood (:func:`gpd_fit`).
    """

    conservative: bool = False
    fast: bool = False

    def quantile(self, maxima: FloatArray, p: float, what: str) -> TailEstimate:
        """:func:`tail_quantile` with these options."""
        return tail_quantile(maxima, p, what, self.conservative, self.fast)


#: The paper-era default: refuse a too short log, scipy's fit.
DEFAULT_TAILS = TailFit()


def min_samples(p: float) -> int:
    """The fewest per-action maxima :func:`upper_quantile` accepts for a rate ``p``."""
    return max(2 * _MIN_TAIL, math.ceil(MIN_EXPECTED / p))


def upper_quantile(maxima: FloatArray, p: float, what: str = "statistic") -> float:
    """The value a per-action maximum exceeds with probability ``p`` (capped, see the module).

    Args:
        maxima: One maximum per action of normal operation, finite.
        p: The exceedance probability, in (0, 1).
        what: What the maxima are, for the error message.

    Returns:
        :attr:`TailEstimate.value` of :func:`tail_quantile`: at least ``max(maxima)``.

    Raises:
        ConfigError: If there are fewer than :func:`min_samples` maxima.
    """
    return tail_quantile(maxima, p, what).value


def _profile(theta: FloatArray, x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Grimshaw's profile log-likelihood of a GPD at each ``theta``, and the shapes there."""
    shape = np.log1p(theta[:, None] * x[None, :]).mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ll = -x.shape[0] * (np.log(shape / theta) + shape + 1.0)
    return np.where(np.isfinite(ll) & (shape >= -1.0), ll, -np.inf), shape


def gpd_fit(excess: FloatArray, fast: bool = False) -> tuple[float, float]:
    """The maximum-likelihood ``(shape, scale)`` of a GPD (location 0) for the excesses.

    ``fast``: by the profile likelihood over ``theta`` (the module docstring), else by
    :meth:`scipy.stats.genpareto.fit`.
    """
    x = np.asarray(excess, dtype=np.float64)
    if not fast:
        with warnings.catch_warnings():  # the optimizer's own warnings on awkward samples
            warnings.simplefilter("ignore")
            shape, _, scale = stats.genpareto.fit(x, floc=0.0)
        return float(shape), float(scale)
    mean = float(x.mean())
    grid = np.concatenate(
        [-np.linspace(1e-6, 1.0 - 1e-6, 80) / x.max(), np.geomspace(1e-6, 1e3, 120) / mean]
    )
    ll, shapes = _profile(grid, x)
    k = int(np.argmax(ll))
    if ll[k] <= -x.shape[0] * (math.log(mean) + 1.0):  # the exponential (shape 0) is better
        return 0.0, mean
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.shape[0] - 1)]
    if lo < 0.0 < hi:  # keep theta's sign (the profile is undefined at 0)
        lo, hi = (lo, grid[k]) if grid[k] < 0.0 else (grid[k], hi)
    with warnings.catch_warnings():  # Brent's steps across -inf (outside the support)
        warnings.simplefilter("ignore")
        best = optimize.minimize_scalar(
            lambda t: -float(_profile(np.array([t]), x)[0][0]),
            bounds=(min(lo, hi), max(lo, hi)),
            method="bounded",
        )
    ll_best, shape_best = _profile(np.array([best.x]), x)
    theta, shape = (best.x, shape_best[0]) if ll_best[0] >= ll[k] else (grid[k], shapes[k])
    return float(shape), float(shape / theta)


def tail_quantile(
    maxima: FloatArray,
    p: float,
    what: str = "statistic",
    conservative: bool = False,
    fast: bool = False,
    least: int | None = None,
) -> TailEstimate:
    """The value a per-action maximum exceeds with probability ``p``, and how it was found.

    Args:
        maxima: One maximum per action of normal operation, finite.
        p: The exceedance probability, in (0, 1).
        what: What the maxima are, for the error message.
        conservative: Where there are too few maxima for ``p`` (but at least
            :data:`MIN_BOUND_ACTIONS`), return the empirical bound (method ``"bound"``)
            instead of refusing.
        fast: Fit the tail by the profile likelihood (:func:`gpd_fit`).
        least: The fewest maxima accepted, instead of :func:`min_samples` (the held-out
            blocks of :mod:`sgreward.calibration._blocks` fit the tails a calibration fitted
            from all of them).

    Returns:
        A :class:`TailEstimate`; its value is at least ``max(maxima)`` and at most the
        empirical bound ``median + CAP_FACTOR (max - median)`` unless empirical.

    Raises:
        ConfigError: If there are fewer than :func:`min_samples` maxima (with
            ``conservative``: fewer than :data:`MIN_BOUND_ACTIONS`).
    """
    x = np.sort(np.asarray(maxima, dtype=np.float64))
    n = x.shape[0]
    need = min_samples(p) if least is None else least
    if conservative and MIN_BOUND_ACTIONS <= n < need:
        largest = float(x[-1])
        median = float(np.median(x))
        bound = median + CAP_FACTOR * (largest - median)
        return TailEstimate(max(bound, largest), "bound", None, bound, largest)
    if n < need:
        floor = f" (at least {MIN_BOUND_ACTIONS} for a conservative bound)" if conservative else ""
        raise ConfigError(
            f"too little normal data to set a false-alarm rate of {p:.2g} per action for "
            f"the {what}: {n} actions, need at least {need}{floor}; record more "
            "normal operation or ask for a larger false_alarm",
            field="false_alarm",
        )
    largest = float(x[-1])
    median = float(np.median(x))
    bound = median + CAP_FACTOR * (largest - median)
    if n * p >= EMPIRICAL_EXCEEDANCES:
        return TailEstimate(
            float(np.quantile(x, 1.0 - p, method="higher")), "empirical", None, bound, largest
        )
    k = max(_MIN_TAIL, int(_TAIL_SHARE * n))
    u = x[n - k - 1]
    excess = x[n - k :] - u
    if excess.max() <= 0.0:  # the tail is flat (ties at the top): nothing to extrapolate
        return TailEstimate(largest, "empirical", None, bound, largest)
    shape, scale = gpd_fit(excess, fast)
    q = float(u + stats.genpareto.ppf(1.0 - p * n / k, shape, loc=0.0, scale=scale))
    fitted = q if math.isfinite(q) else math.inf
    if fitted > bound:
        return TailEstimate(max(bound, largest), "capped", fitted, bound, largest)
    return TailEstimate(max(fitted, largest), "gpd", fitted, bound, largest)
