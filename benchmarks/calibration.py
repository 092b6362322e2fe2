"""Calibration on held-out data: false alarms at the requested rate, anomalies caught.

For each requested false-alarm rate, calibrates the four synthetic sensors of
:class:`sgreward.testing.synthetic.SyntheticRobot` from ``--calibration-actions`` actions
of normal operation, then on ``--actions`` further (held-out) normal actions counts the
actions on which any sensor's ``M_E`` falls below 0.5 (the acceptance: at most twice the
rate), and on ``--anomalies`` actions per anomaly kind and sensor (injected into held-out
actions, :func:`sgreward.testing.synthetic.inject`) the share the sensor concerned rates
below 0.5. With ``--ant LOG.csv`` it also measures the Ant's calibrated config
(``configs/ant.toml``) on held-out walks (``examples/ant_walk_log.py --seed 100``).

Usage: ``python benchmarks/calibration.py [--rates 1e-2 1e-3] [--actions 100000]
[--predictor auto|svr|linear] [--ant results/ant/heldout.csv]``
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

import sgreward
from sgreward import RewardGenerator
from sgreward.calibration import fit_calibration
from sgreward.testing.synthetic import ANOMALIES, SYNTHETIC_SENSORS, SyntheticRobot, inject

ROOT = Path(__file__).resolve().parent.parent


def _base(predictor: str) -> sgreward.SGRConfig:
    return sgreward.paper_config().with_predictor(kind=predictor)


def _alarms(gen: RewardGenerator, blocks: list[np.ndarray], desc: str) -> int:
    return sum(
        bool(gen.evaluate_action(b).active.any()) for b in tqdm(blocks, desc=desc, unit="action")
    )


def synthetic(rate: float, args: argparse.Namespace) -> dict[str, object]:
    robot = SyntheticRobot(np.random.default_rng(0))
    start = time.perf_counter()
    cal = fit_calibration(
        robot.actions(args.calibration_actions),
        robot.sensors(),
        rate,
        base=_base("linear" if args.predictor == "linear" else "svr"),
        choose_predictor=args.predictor == "auto",
    )
    seconds = time.perf_counter() - start
    gen = RewardGenerator.from_config(cal.config)
    held_out = robot.actions(args.actions)
    alarms = _alarms(gen, held_out, f"held-out normal, rate {rate:g}")
    spread = np.ptp(np.concatenate(held_out[:1000]), axis=0)
    rng = np.random.default_rng(5)
    detection: dict[str, dict[str, float]] = {}
    clipped: dict[str, dict[str, float]] = {}  # anomalous actions with a reading clipped
    for kind in ANOMALIES:
        # the busy sensors; the bump switch is normally 0 and its range is [0, 1]: SGR sees
        # no departure of a switch, stuck closed included (README, "What SGR cannot see")
        for column, name in enumerate(SYNTHETIC_SENSORS[:3]):
            hits = clips = 0
            for _ in range(args.anomalies):
                twin = gen.copy()
                block = inject(robot.action(), kind, column, float(spread[column]), rng)
                result = twin.evaluate_action(block)
                hits += bool(result.active[column])
                clips += bool(result.clipped[column])
            detection.setdefault(kind, {})[name] = hits / args.anomalies
            clipped.setdefault(kind, {})[name] = clips / args.anomalies
    return {
        "rate": rate,
        "calibration_actions": args.calibration_actions,
        "calibration_s": round(seconds, 1),
        "predictors": {spec.name: spec.predictor.kind for spec in cal.config.sensors},
        "in_sample": cal.measured,
        "held_out_actions": args.actions,
        "held_out_alarms": alarms,
        "held_out_rate": alarms / args.actions,
        "within_2x": alarms / args.actions <= 2 * rate,
        "detection": detection,
        "clipped": clipped,
    }


def ant(log: Path) -> dict[str, object]:
    from sgreward.replay import evaluate_log

    gen = RewardGenerator.from_config(sgreward.load_config(ROOT / "configs" / "ant.toml"))
    n = alarms = 0
    for action in evaluate_log(log, gen, action_column="action"):
        n += 1
        alarms += bool(action.result.active.any())
    return {"log": str(log), "actions": n, "alarms": alarms, "rate": alarms / max(n, 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rates", type=float, nargs="+", default=[1e-2, 1e-3])
    parser.add_argument("--calibration-actions", type=int, default=100_000)
    parser.add_argument("--actions", type=int, default=100_000, help="held-out normal actions")
    parser.add_argument("--anomalies", type=int, default=200, help="per kind and sensor")
    parser.add_argument(
        "--predictor",
        choices=["auto", "svr", "linear"],
        default="auto",
        help="auto: the SVR, replaced by the linear AR where its normal errors are narrower "
        "(sgreward calibrate's default); svr: the SVR kept (--keep-svr)",
    )
    parser.add_argument("--ant", type=Path, default=None, help="a held-out Ant walk log")
    parser.add_argument("--out", type=Path, default=Path("results/calibration.json"))
    args = parser.parse_args()
    results: dict[str, object] = {"predictor": args.predictor}
    results["synthetic"] = [synthetic(rate, args) for rate in args.rates]
    if args.ant is not None:
        results["ant"] = ant(args.ant)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1) + "\n")
    for r in results["synthetic"]:  # type: ignore[attr-defined]
        worst = min(min(d.values()) for d in r["detection"].values())
        print(
            f"rate {r['rate']:g}: held-out {r['held_out_rate']:.2e} on {r['held_out_actions']} "
            f"actions (<= 2x: {r['within_2x']}); in-sample {r['in_sample']:.2e}; lowest "
            f"detection {worst:.3f}"
        )
    if "ant" in results:
        print(f"Ant: {results['ant']}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
