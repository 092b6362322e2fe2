"""Synthetic sensors for testing calibration: normal operation and injected anomalies.

Four sensors of different kinds, sampled ``n_inputs`` times per action:

* ``vibration``: uniform noise around a level (bounded, like Eq. 20's);
* ``temperature``: a Gaussian AR(1) process around 40 (correlated from input to input and
  across actions);
* ``current``: a slow sine plus small Gaussian noise (busy, predictable);
* ``bump``: a contact switch, 0 almost always, a rare normal 1 (silent; range [0, 1]).

:func:`inject` turns an action into one of the anomalies SGR's indicators exist for.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sgreward._types import FloatArray
from sgreward.core.sensor import SensorSpec

__all__ = ["ANOMALIES", "BELOW_ANOMALIES", "SYNTHETIC_SENSORS", "SyntheticRobot", "inject"]

SYNTHETIC_SENSORS: tuple[str, ...] = ("vibration", "temperature", "current", "bump")
#: Anomaly kinds and the indicator (Eq.) each is for.
ANOMALIES: dict[str, str] = {
    "level": "magnitude (Eq. 1)",
    "spike": "predictability (Eq. 4)",
    "jump": "predictability (Eq. 4)",
    "burst": "predictability (Eq. 4)",
    "silent": "time with no input (Eq. 7)",
}
#: Anomalies only Eq. 1 looking below catches (a sensor's ``direction``, beyond the paper).
BELOW_ANOMALIES: dict[str, str] = {"drop": "magnitude (Eq. 1) looking below"}


@dataclass
class SyntheticRobot:
    """A robot whose four sensors run in normal operation, action after action.

    Attributes:
        rng: The random stream.
        n_inputs: Inputs per action.
    """

    rng: np.random.Generator
    n_inputs: int = 100
    _temperature: float = 40.0
    _t: int = field(default=0)

    @staticmethod
    def sensors() -> list[str | SensorSpec]:
        """What :func:`sgreward.calibrate` needs: names, and the bump switch's range."""
        return ["vibration", "temperature", "current", SensorSpec("bump", 0.0, 1.0)]

    def action(self) -> FloatArray:
        """The next action's block ``(n_inputs, 4)`` of normal operation."""
        n, rng = self.n_inputs, self.rng
        vibration = 2.0 + 0.5 * rng.uniform(-1.0, 1.0, n)
        temperature = np.empty(n)
        shocks = rng.normal(0.0, 0.5, n)
        for j in range(n):
            self._temperature = 40.0 + 0.9 * (self._temperature - 40.0) + shocks[j]
            temperature[j] = self._temperature
        t = self._t + np.arange(n)
        current = 5.0 + np.sin(2 * np.pi * t / 400.0) + rng.normal(0.0, 0.05, n)
        bump = (rng.random(n) < 0.002).astype(np.float64)
        self._t += n
        return np.column_stack([vibration, temperature, current, bump])

    def actions(self, k: int) -> list[FloatArray]:
        """The next ``k`` actions."""
        return [self.action() for _ in range(k)]


def inject(
    block: FloatArray, kind: str, column: int, spread: float, rng: np.random.Generator
) -> FloatArray:
    """An anomalous copy of ``block`` in one sensor's column.

    Args:
        block: A normal action.
        kind: One of :data:`ANOMALIES`: ``"level"`` (every input raised by ``2 spread``),
            ``"spike"`` (one input raised by ``2 spread``), ``"jump"`` (the second half
            lowered by ``2 spread``), ``"burst"`` (the deviations from the action's mean
            multiplied by 10 over 20 inputs), ``"silent"`` (every input 0); or of
            :data:`BELOW_ANOMALIES`: ``"drop"`` (every input lowered by ``2 spread``).
        column: The sensor.
        spread: The sensor's normal spread (largest minus smallest normal input).
        rng: Where the spike falls.
    """
    out = block.copy()
    x = out[:, column]
    n = x.shape[0]
    if kind == "level":
        x += 2.0 * spread
    elif kind == "spike":
        x[int(rng.integers(n // 4, n))] += 2.0 * spread
    elif kind == "jump":
        x[n // 2 :] -= 2.0 * spread
    elif kind == "burst":
        start = int(rng.integers(n // 4, n - 20))
        part = x[start : start + 20]
        x[start : start + 20] = part.mean() + 10.0 * (part - part.mean())
    elif kind == "silent":
        x[:] = 0.0
    elif kind == "drop":
        x -= 2.0 * spread
    else:
        kinds = [*ANOMALIES, *BELOW_ANOMALIES]
        raise ValueError(f"unknown anomaly {kind!r}; choose from {kinds}")
    return out
