"""The golden stream: recorded sensor inputs and the rewards sgreward 0.3.0 gave for them.

``python tests/data/golden_stream.py`` wrote ``golden_stream.npz`` once, at commit d961e5d
(before the 0.4 speed work); ``tests/test_golden.py`` checks today's engine against it.
Re-running this script records the *current* engine's numbers, so only do it deliberately.

``golden_linear_0_4.npz`` holds the linear rewards of 0.4's running-sums engine as it was at
6d675a9 (the allocation-free kernels after it must give them bit for bit).

Four sensors (a Hopper-like height, tilt, joint speed and forward speed), 400 actions: the
first 300 of one input each (an RL step), then 100 of 1-6 inputs; random walks with bursts
of danger so that every indicator moves.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sgreward import PredictorSpec, RewardGenerator, SensorSpec
from sgreward.core.integration import WeightedAverageIntegration

KINDS = ("linear", "svr", "last")
RANGES = (("height", 0.0, 2.0), ("tilt", 0.0, 1.5), ("joint", 0.0, 30.0), ("speed", 0.0, 5.0))


def generator(kind: str, integration: str = "logarithmic") -> RewardGenerator:
    """The golden stream's generator for a predictor kind."""
    specs = [
        SensorSpec(
            name=name,
            min=lo,
            max=hi,
            n=0.05,
            delta0=0.4 * (hi - lo),
            beta=0.01,
            s=0.03 * (hi - lo),
            k=1.4426950408889634,
            gamma_t=0.9,
            out_of_range="keep",
            predictor=PredictorSpec(kind=kind, window=5, history=60),  # type: ignore[arg-type]
        )
        for name, lo, hi in RANGES
    ]
    method = WeightedAverageIntegration() if integration == "weighted_average" else None
    return RewardGenerator(specs, method, gamma_e=0.02)


def stream() -> tuple[np.ndarray, np.ndarray]:
    """``(inputs (n, 4), lengths (400,))``: the recorded inputs and each action's count."""
    rng = np.random.default_rng(20261222)
    lengths = np.concatenate([np.ones(300, dtype=np.int64), rng.integers(1, 7, 100)])
    n = int(lengths.sum())
    centre = np.array([1.2, 0.1, 6.0, 1.0])
    scale = np.array([0.05, 0.03, 1.5, 0.3])
    walk = centre + np.cumsum(rng.normal(0.0, 0.2, (n, 4)), axis=0) * scale * 0.2
    burst = rng.random(n) < 0.08
    walk[burst] += rng.normal(0.0, 4.0, (int(burst.sum()), 4)) * scale
    return np.abs(walk), lengths


def record(kind: str, integration: str = "logarithmic") -> tuple[np.ndarray, np.ndarray]:
    """``(rewards (400,), evaluations (400, 4))`` of the stream under ``kind``."""
    inputs, lengths = stream()
    gen = generator(kind, integration)
    rewards, evaluations = [], []
    start = 0
    for length in lengths:
        result = gen.evaluate_action(inputs[start : start + length])
        rewards.append(result.reward)
        evaluations.append(result.evaluations)
        start += int(length)
    return np.array(rewards), np.array(evaluations)


def main() -> None:
    """Write ``golden_stream.npz`` beside this file."""
    inputs, lengths = stream()
    arrays: dict[str, np.ndarray] = {"inputs": inputs, "lengths": lengths}
    for kind in KINDS:
        arrays[f"rewards_{kind}"], arrays[f"evaluations_{kind}"] = record(kind)
    arrays["rewards_linear_weighted"], _ = record("linear", "weighted_average")
    np.savez_compressed(Path(__file__).with_suffix(".npz"), **arrays)


if __name__ == "__main__":
    main()
