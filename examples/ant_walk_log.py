"""Record a log of the SensorAnt walking normally, for ``sgreward calibrate``.

Runs :class:`sgreward.envs.mujoco.TrotGait` (a scripted walk, with a little Gaussian
noise on the controls so that the log covers more than one limit cycle) for a number of
episodes and writes every physics sub-step's sensor readings to a CSV file, one row per
input and an ``action`` column numbering the actions (5 inputs each), as
``sgreward calibrate --action-column action`` reads it. Episodes in which the Ant falls
(Ant-v5's unhealthy state) are dropped: they are not normal operation.

Run ``make ant-config`` (this script, then ``sgreward calibrate``) to rebuild
``configs/ant.toml``; or ``python examples/ant_walk_log.py --out walk.csv``.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path
from typing import cast

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import sgreward.envs  # noqa: F401  (registers sgreward/SensorAnt-v0)
from sgreward.envs.mujoco import SENSOR_NAMES, SensorAntEnv, TrotGait


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=20, help="walks of --steps actions")
    parser.add_argument("--steps", type=int, default=1000, help="actions per walk")
    parser.add_argument("--noise", type=float, default=0.1, help="control noise (std)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/ant/walk.csv"))
    args = parser.parse_args()
    env = gym.make("sgreward/SensorAnt-v0", max_episode_steps=args.steps)
    gait, rng = TrotGait(), np.random.default_rng(args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    kept = dropped = action_id = 0
    with open(args.out, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["action", *SENSOR_NAMES])
        for episode in tqdm(range(args.episodes), desc="walks", unit="walk"):
            env.reset(seed=args.seed + episode)
            rows: list[list[object]] = []
            for step in range(args.steps):
                ant = cast(SensorAntEnv, env.unwrapped)
                u = gait.action(ant, step) + rng.normal(0.0, args.noise, 8)
                _, _, terminated, _, info = env.step(np.clip(u, -1, 1).astype(np.float32))
                rows += [[action_id + step, *map(repr, r)] for r in info["sensors"].tolist()]
                if terminated:
                    break
            if terminated:
                dropped += 1
                continue
            writer.writerows(rows)
            kept += 1
            action_id += args.steps
    print(f"wrote {args.out}: {kept} walks of {args.steps} actions ({dropped} fell, dropped)")


if __name__ == "__main__":
    main()
