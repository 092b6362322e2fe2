"""Upper quantiles of per-action maxima, extrapolated into the tail where data run out.

A false-alarm rate ``p`` per action needs the value that the per-action maximum of an
indicator's statistic exceeds with probability ``p`` (a running mean, a prediction error,
a zero run). Where the sample holds enough exceedances (``n p >= 10``) the empirical
quantile is used. Beyond that the tail is modelled by peaks over a threshold: the
exceedances of the largest 5% (at least 20) over their threshold ``u`` are fitted by a
generalized Pareto distribution (:data:`scipy.stats.genpareto`, maximum likelihood, location
0), whose quantile extrapolates (Pickands-Balkema-de Haan). The estimate is never below
the largest value seen.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy import stats

from sgreward._types import FloatArray
from sgreward.errors import ConfigError

__all__ = ["EMPIRICAL_EXCEEDANCES", "MIN_EXPECTED", "min_samples", "upper_quantile"]

#: Expected exceedances above which the empirical quantile is used.
EMPIRICAL_EXCEEDANCES = 10
#: Fewest expected exceedances ``n p`` the tail model may extrapolate from.
MIN_EXPECTED = 0.05
_TAIL_SHARE = 0.05
_MIN_TAIL = 20


def min_samples(p: float) -> int:
    """The fewest per-action maxima :func:`upper_quantile` accepts for a rate ``p``."""
    return max(2 * _MIN_TAIL, math.ceil(MIN_EXPECTED / p))


def upper_quantile(maxima: FloatArray, p: float, what: str = "statistic") -> float:
    """The value a per-action maximum exceeds with probability ``p``.

    Args:
        maxima: One maximum per action of normal operation, finite.
        p: The exceedance probability, in (0, 1).
        what: What the maxima are, for the error message.

    Returns:
        The estimate, at least ``max(maxima)``.

    Raises:
        ConfigError: If there are fewer than :func:`min_samples` maxima.
    """
    x = np.sort(np.asarray(maxima, dtype=np.float64))
    n = x.shape[0]
    if n < min_samples(p):
        raise ConfigError(
            f"too little normal data to set a false-alarm rate of {p:.2g} per action for "
            f"the {what}: {n} actions, need at least {min_samples(p)}; record more normal "
            "operation or ask for a larger false_alarm",
            field="false_alarm",
        )
    if n * p >= EMPIRICAL_EXCEEDANCES:
        return float(np.quantile(x, 1.0 - p, method="higher"))
    k = max(_MIN_TAIL, int(_TAIL_SHARE * n))
    u = x[n - k - 1]
    excess = x[n - k :] - u
    if excess.max() <= 0.0:  # the tail is flat (ties at the top): nothing to extrapolate
        return float(x[-1])
    with warnings.catch_warnings():  # the optimizer's own warnings on awkward samples
        warnings.simplefilter("ignore")
        shape, _, scale = stats.genpareto.fit(excess, floc=0.0)
    q = u + stats.genpareto.ppf(1.0 - p * n / k, shape, loc=0.0, scale=scale)
    if not math.isfinite(q):
        q = x[-1] + (x[-1] - u)
    return float(max(q, x[-1]))
