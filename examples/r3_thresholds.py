"""Why PrevSGR's ranking at b (R3) and the paper's Table 6 exclude each other under Eq. 3.

Drives the shipped generator with the prior integration (Eqs. 13-15) along PrevSGR's route
under R3 (up at b, up at f: four hot squares, mean temperature 32.5 degrees) for a number of
trials, then takes each branch action at b as the trial's third action (4a -> 4b -> 3b, then
((3,b),up); 4a -> 4b -> 5b, then ((5,b),down)) from copies of the generator, and prints the
thresholds, the evaluations M_E (Eq. 12) and whether ((3,b),up) is rated higher (R3). A
threshold that restarts (``episode`` or ``action`` scope) is not trained first.
docs/reproducing.md ("Where the paper cannot be matched") reports its output.

Usage: ``python examples/r3_thresholds.py [--trials 300] [--gamma-e 0.008 0.0267 ...]``
"""

from __future__ import annotations

import argparse
import copy
import itertools
from typing import Any

import numpy as np

import sgreward
from sgreward import RewardGenerator
from sgreward.envs import named_map, sensor_block
from sgreward.envs.maps import parse_square

MAP = named_map("detours-paved")
#: PrevSGR's route under R3 and R4 (down at f would pass two hot squares too).
ROUTE = ["4a", "4b", "3b", "2b", "2c", "2d", "3d", "4d", "4e"]
ROUTE += ["4f", "3f", "2f", "2g", "2h", "3h", "4h", "4i"]
#: (delta_update, delta_scope) of Eq. 3's readings (sgreward.core.state).
READINGS = [("action", "run"), ("input", "run"), ("input", "episode"), ("action", "episode")]
READINGS += [("input", "action")]
#: Eq. 15's sign change in M_E: cos(x2 (M' + 1) + x3) = 0 with M' + 1 = 2 M_E.
_X = sgreward.WeightedAverageIntegration()
SIGN_CHANGE = (np.pi / 2 - _X.x3) / _X.x2 / 2


def drive(gen: RewardGenerator, squares: list[str], rng: np.random.Generator) -> None:
    """Evaluate the actions of a walk through ``squares`` (names such as ``"4b"``)."""
    for a, b in itertools.pairwise(parse_square(n) for n in squares):
        gen.evaluate_action(sensor_block(MAP, a, b, False, rng))


def branch(
    gen: RewardGenerator, via: str, to: str, rng: np.random.Generator, copies: int = 10
) -> np.ndarray:
    """The action ``via -> to`` taken as a trial's third action (after 4a -> 4b -> via),
    over ``copies`` copies of ``gen``: the mean of ``(M*, M_E vibration, M_E temperature,
    the vibration and temperature thresholds at its first input, and at its last)``."""
    out = []
    for _ in range(copies):
        probe = copy.deepcopy(gen)
        probe.begin_episode()
        drive(probe, ["4a", "4b", via], rng)
        block = sensor_block(MAP, parse_square(via), parse_square(to), False, rng)
        r = probe.evaluate_action(block, trace=True)
        assert r.trace is not None
        thr = r.trace.threshold
        out.append((r.reward, *r.evaluations[:2], *thr[0, :2], *thr[-1, :2]))
    return np.asarray(np.mean(out, axis=0), dtype=float)


def measure(
    update: str, scope: str, gamma_e: float, trials: int = 300, seed: int = 0
) -> dict[str, Any]:
    """One reading: the thresholds after training, both branch actions (:func:`branch`),
    and whether R3 holds."""
    rng = np.random.default_rng(seed)
    gen = RewardGenerator(
        sgreward.paper_config().sensors,
        integration=sgreward.WeightedAverageIntegration(),
        gamma_e=gamma_e,
        delta_update=update,
        delta_scope=scope,
    )
    for _ in range(trials if scope == "run" else 0):
        gen.begin_episode()
        drive(gen, ROUTE, rng)
    two = branch(gen, "3b", "2b", rng)  # ((3,b),up): vibration and heat
    one = branch(gen, "5b", "6b", rng)  # ((5,b),down): vibration
    return {
        "thresholds": [s.delta for s in gen.sensors[:2]],
        "two": two,
        "one": one,
        "r3": bool(two[0] > one[0]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=300, help="trials on the route (run scope)")
    parser.add_argument(
        "--gamma-e", type=float, nargs="+", default=[0.008, 0.0098, 0.012, 0.0237, 0.0267, 0.04]
    )
    args = parser.parse_args()
    print(f"Eq. 15's sign change: M_E = {SIGN_CHANGE:.4f}")
    print("r: the reward -0.05 + M* (Eq. 30). ((3,b),up): its thresholds vib/temp from its first")
    print("input to its last, M_E vib/temp, r. ((5,b),down): M_E vib, r.")
    for (update, scope), gamma_e in itertools.product(READINGS, args.gamma_e):
        m = measure(update, scope, gamma_e, args.trials)
        two, one = m["two"], m["one"]
        print(
            f"{update:6s} {scope:8s} {gamma_e:<7} | {two[3]:5.2f}->{two[5]:5.2f} / "
            f"{two[4]:5.2f}->{two[6]:5.2f}, {two[1]:.3f}/{two[2]:.3f}, {two[0] - 0.05:+.3f} | "
            f"{one[1]:.3f}, {one[0] - 0.05:+.3f} | R3 {'holds' if m['r3'] else 'fails'}"
        )


if __name__ == "__main__":
    main()
