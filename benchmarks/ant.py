"""Steps per second of the SensorAnt: Ant-v5, sensors off, sensors on, sensors + SGR.

Random actions (seeded), episodes restarted on termination, one core; each variant is
timed over ``--steps`` steps after 200 warm-up steps, best of ``--repeats``, all in one
run so that the ratios compare like with like.

Usage: ``python benchmarks/ant.py [--steps 5000] [--repeats 3]``
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import sgreward.envs  # noqa: F401
from sgreward import RewardGenerator, load_config
from sgreward.gym import SGRReward

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "ant.toml"


def variants() -> dict[str, Any]:
    return {
        "Ant-v5 (gymnasium)": lambda: gym.make("Ant-v5"),
        "SensorAnt, capture_sensors=False": lambda: gym.make(
            "sgreward/SensorAnt-v0", capture_sensors=False
        ),
        "SensorAnt (sensors in info)": lambda: gym.make("sgreward/SensorAnt-v0"),
        "SensorAnt + SGRReward (configs/ant.toml)": lambda: SGRReward(
            gym.make("sgreward/SensorAnt-v0"), RewardGenerator.from_config(load_config(CONFIG))
        ),
    }


def steps_per_second(make: Any, steps: int) -> float:
    env = make()
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps + 200)]
    for a in actions[:200]:
        if any(env.step(a)[2:4]):
            env.reset()
    start = time.perf_counter()
    for a in actions[200:]:
        if any(env.step(a)[2:4]):
            env.reset()
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rates = {}
    for name, make in variants().items():
        rates[name] = max(steps_per_second(make, args.steps) for _ in range(args.repeats))
    base = rates["Ant-v5 (gymnasium)"]
    print("| variant | steps/s | relative to Ant-v5 |\n|---|---|---|")
    for name, rate in rates.items():
        print(f"| {name} | {rate:,.0f} | {rate / base:.2f} |")
    print(f"\n(numpy {np.__version__}, {args.steps} steps, best of {args.repeats})")


if __name__ == "__main__":
    main()
