"""One sensor: its constants (Tables 2-3) and its per-input pass (Eqs. 1-12).

:class:`SensorSpec` holds the constants of Eqs. 1-8; :func:`sensor_pass` runs the
recurrences of Eqs. 2, 3, 8 and 12 and the indicators of Eqs. 1, 4, 7, 9-11
(:mod:`sgreward.core.indicators`) over a block of one sensor's inputs, input by input, in
the order of the paper's per-input definition, so a block of ``n`` inputs and ``n`` blocks
of one input give bit-identical results. What a sensor learns lives in the generator's
state (:mod:`sgreward.core.state`).

Reconstruction choices (the paper leaves them open, see the README):

* Eq. 1 at input ``t_n`` uses the threshold from *before* Eq. 3 updates it with that input.
* Eq. 4 uses the prediction from the ``L`` inputs just before ``t_n`` in the sensor's
  stream, which for the first inputs of an action reach back into the previous action.
  Until the stream holds ``L`` inputs, or before the predictor has been fitted once, the
  indicator is neutral (``E_P = 1``).
* Eq. 7 at input ``t_n`` uses ``d`` after Eq. 8 has counted that input.

Beyond the paper: Eq. 1 looks upwards only (``direction = "above"``, the default). A sensor
may also declare ``"below"``, Eq. 1's sigmoid mirrored around the threshold (``mu``
replaced by ``2 delta - mu``: danger where the running mean falls as far below ``delta``
as ``(max + delta) / 2`` lies above it), or ``"both"``, the more dangerous of the two
(the larger exponent). ``"above"`` runs exactly the paper's arithmetic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from sgreward._jit import jit
from sgreward._validation import check_choice, check_number, config_error
from sgreward.core.indicators import (
    BELOW_LN2,
    combine_indicators,
    logistic,
    magnitude_exponent,
    no_input_exponent,
    predictability_exponent,
)
from sgreward.core.predictors import PredictorSpec

__all__ = [
    "DIRECTIONS",
    "KEEP_SPANS",
    "OUT_OF_RANGE",
    "RANGE_LIMIT",
    "TRACE_FIELDS",
    "SensorSpec",
    "sensor_pass",
]

#: Largest magnitude of a sensor's ``min`` and ``max``.
RANGE_LIMIT = 1e12
#: What a reading outside ``[min, max]`` does.
OUT_OF_RANGE: tuple[str, ...] = ("clip", "error", "keep")
OutOfRange = Literal["clip", "error", "keep"]
#: How far beyond ``[min, max]``, in spans ``max - min``, ``out_of_range = "keep"`` keeps a
#: reading before it saturates (so that sums and squared errors stay finite).
KEEP_SPANS = 1000.0


#: Which way Eq. 1 looks (beyond the paper: the paper's is ``"above"``); the index is the
#: code :func:`sensor_pass` takes.
DIRECTIONS: tuple[str, ...] = ("above", "below", "both")
Direction = Literal["above", "below", "both"]

#: Rows of the trace array filled by :func:`sensor_pass`.
TRACE_FIELDS = ("mu", "threshold", "prediction", "e_m", "e_p", "e_t", "e", "m", "m_e")


@dataclass(frozen=True)
class SensorSpec:
    """Constants of one sensor (Tables 2-3), validated on construction.

    Attributes:
        name: Unique sensor name (a column of a sensor log, a key in a config).
        min: Minimum input value, sensor units (Table 2); scales the predictor's data.
        max: Maximum input value ``max_i``, sensor units (Table 2, Eq. 1).
        n: Steepness ``N_i`` of the magnitude sigmoid (Eq. 1), > 0.
        delta0: Initial threshold ``delta_i`` (Eq. 3), sensor units.
        beta: Threshold learning rate ``beta_i`` (Eq. 3), in (0, 1].
        s: Tolerance ``S_i`` of the prediction error (Eq. 4), squared sensor units, > 0.
        k: Time constant ``k_i`` of the no-input indicator (Eq. 7), inputs, > 0.
        gamma_t: Attenuation ``gamma_i`` of the no-input counter (Eq. 8), in [0, 1].
        out_of_range: What a reading outside ``[min, max]`` does: ``"clip"`` (default)
            saturates it to the range, as a sensor's converter would, and counts it in
            :attr:`~sgreward.ActionEvaluation.clipped`; ``"error"`` rejects the reading
            with :class:`~sgreward.errors.SensorInputError`; ``"keep"`` passes it on as it
            is (counted too), saturating only :data:`KEEP_SPANS` spans beyond the range: for
            a ``max`` that is Eq. 1's parameter rather than a physical bound, as
            :func:`sgreward.calibrate` sets it, so that a spike above it keeps its size for
            Eq. 4.
        predictor: Settings of the input predictor (Eqs. 5-6).
        direction: Which way Eq. 1 looks: ``"above"`` (the paper's), ``"below"`` (the
            sigmoid mirrored around the threshold) or ``"both"`` (the more dangerous of
            the two); beyond the paper.
        topic: Where a ROS 2 bag holds the sensor's readings (``sgreward evaluate BAG``),
            or ``None``.
        field: The field path in the topic's messages (``linear_acceleration.z``,
            ``effort[3]``), or ``None`` (the message's only number).
    """

    name: str
    min: float
    max: float
    n: float = 0.08
    delta0: float = 0.0
    beta: float = 0.001
    s: float = 20.0
    k: float = 250.0
    gamma_t: float = 0.9
    out_of_range: OutOfRange = "clip"
    predictor: PredictorSpec = field(default_factory=PredictorSpec)
    direction: Direction = "above"
    topic: str | None = None
    field: str | None = None  # after every use of dataclasses.field above

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise config_error(
                "SensorSpec", "name", f"name must be a non-empty string, got {self.name!r}"
            )
        owner = f"SensorSpec {self.name!r}"
        span = "readings are clipped to [min, max] and summed by Eq. 2; this keeps sums finite"
        check_number(owner, "min", self.min, ge=-RANGE_LIMIT, le=RANGE_LIMIT, why=span)
        check_number(owner, "max", self.max, gt=self.min, le=RANGE_LIMIT, why=span)
        check_number(owner, "n", self.n, gt=0, le=1e6, why="Eq. 1's sigmoid is flat beyond")
        check_number(
            owner, "delta0", self.delta0, ge=self.min, lt=self.max, why="a threshold in range"
        )
        check_number(owner, "beta", self.beta, gt=0, le=1, why="Eq. 3's learning rate")
        check_number(owner, "s", self.s, gt=0, le=1e30, why="Eq. 4's tolerance, squared units")
        check_number(owner, "k", self.k, gt=0, le=1e15, why="Eq. 7's time constant, in inputs")
        check_number(owner, "gamma_t", self.gamma_t, ge=0, le=1, why="Eq. 8's attenuation")
        check_choice(owner, "out_of_range", self.out_of_range, OUT_OF_RANGE)
        if not isinstance(self.predictor, PredictorSpec):
            raise config_error(owner, "predictor", "predictor must be a PredictorSpec")
        check_choice(owner, "direction", self.direction, DIRECTIONS)
        for key in ("topic", "field"):
            value = getattr(self, key)
            if value is not None and (not isinstance(value, str) or not value.strip()):
                raise config_error(
                    owner, key, f"{key} must be a non-empty string (or left out), got {value!r}"
                )

    @property
    def span(self) -> float:
        """``max - min``, the range that scales the predictor's data."""
        return self.max - self.min

    @property
    def clip_bounds(self) -> tuple[float, float]:
        """Where readings saturate: ``(min, max)``, or :data:`KEEP_SPANS` spans beyond."""
        if self.out_of_range != "keep":
            return self.min, self.max
        return self.min - KEEP_SPANS * self.span, self.max + KEEP_SPANS * self.span


@jit
def sensor_pass(
    x: NDArray[np.float64],
    prediction: NDArray[np.float64],
    total: float,
    count: int,
    m_e: float,
    delta: float,
    d: float,
    vmax: float,
    n: float,
    beta: float,
    s: float,
    k: float,
    gamma_t: float,
    gamma_e: float,
    trace: NDArray[np.float64],
    direction: int,
) -> tuple[float, int, float, float, float, bool]:
    """Eqs. 1-12 over one sensor's block, input by input.

    Args:
        x: Inputs, shape ``(n_inputs,)``, sensor units, finite and within the sensor's range.
        prediction: Eq. 6's prediction of each input, NaN where none (then ``E_P = 1``).
        total: Sum of the action's inputs before the block (Eq. 2).
        count: Number of the action's inputs before the block (Eq. 2).
        m_e: ``M_E`` before the block (Eq. 12).
        delta: Threshold before the block (Eq. 3).
        d: No-input counter before the block (Eq. 8).
        vmax: ``max_i`` (Eq. 1).
        n: ``N_i`` (Eq. 1).
        beta: ``beta_i`` (Eq. 3).
        s: ``S_i`` (Eq. 4).
        k: ``k_i`` (Eq. 7).
        gamma_t: Attenuation ``gamma_i`` (Eq. 8).
        gamma_e: Discount rate of Eq. 12.
        trace: Output, shape ``(9, n_inputs)`` (rows :data:`TRACE_FIELDS`) or ``(9, 0)``.
        direction: Eq. 1's direction, the index in :data:`DIRECTIONS` (0: the paper's).

    Returns:
        ``(total, count, m_e, delta, d, active)`` after the block.
    """
    active = False
    keep = trace.shape[1] > 0
    for j in range(x.shape[0]):
        xj = x[j]
        total += xj  # Eq. 2
        count += 1
        mu = total / count
        z = magnitude_exponent(mu, delta, vmax, n)  # Eq. 1
        if direction != 0:  # beyond the paper: mirrored around the threshold
            z_below = magnitude_exponent(2.0 * delta - mu, delta, vmax, n)
            z = z_below if direction == 1 else max(z, z_below)
        # An indicator of 0.5 or more has weight 0 in Eqs. 9-11, so unless it is traced its
        # value is not needed: where it is certainly >= 0.5 (z <= 0 in Eq. 1; an exponent
        # below 0.6931 < ln 2 in Eqs. 4 and 7) the exp is skipped and 1.0 stands in.
        e_m = logistic(z) if (z > 0.0 or keep) else 1.0
        threshold = delta
        # Eq. 3; a mean above max (out_of_range = "keep") counts as max, so that delta
        # never passes max and turns Eq. 1's sigmoid round (identical for "clip", mu <= max)
        delta = delta + beta * (min(mu, vmax) - delta)
        p = prediction[j]
        e_p = 1.0
        if not math.isnan(p):
            q = predictability_exponent(xj - p, s)  # Eqs. 4-5
            if keep or q >= BELOW_LN2:
                e_p = math.exp(-q)
        d = d + 1.0 if xj == 0.0 else gamma_t * d  # Eq. 8
        r = no_input_exponent(d, k)
        e_t = math.exp(-r) if (keep or r >= BELOW_LN2) else 1.0  # Eq. 7
        e, m = combine_indicators(e_m, e_p, e_t)  # Eqs. 9-11
        if m > 0:
            active = True
        m_e = m_e + gamma_e * (e - m_e)  # Eq. 12
        if keep:
            trace[0, j] = mu
            trace[1, j] = threshold
            trace[2, j] = p
            trace[3, j] = e_m
            trace[4, j] = e_p
            trace[5, j] = e_t
            trace[6, j] = e
            trace[7, j] = m
            trace[8, j] = m_e
    return total, count, m_e, delta, d, active
