"""Record the paper's robot driving only on paved, normal squares: a log for calibration.

The robot of section 4 (``sgreward.envs.path_grid``, Eqs. 20-22) stands on the start square
(paved, normal temperature) and moves without hitting a wall: each action's 100 inputs of
vibration ``2 + 0.5 rand``, temperature 20 and collision 0. ``make paper-calibrated``
calibrates ``configs/paper-calibrated.toml`` from it (``sgreward calibrate``), which the
README compares with Table 3's hand-set constants.

Usage: ``python examples/paved_log.py [--actions 2000] [--out results/paved.csv]``
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from sgreward.envs import SENSOR_NAMES, default_map, sensor_block


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--actions", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/paved.csv"))
    args = parser.parse_args()
    grid, rng = default_map(), np.random.default_rng(args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(SENSOR_NAMES)
        for _ in range(args.actions):
            block = sensor_block(grid, grid.start, grid.start, False, rng)
            writer.writerows([repr(float(v)) for v in row] for row in block)
    print(f"wrote {args.out}: {args.actions} actions x 100 inputs of paved driving")


if __name__ == "__main__":
    main()
