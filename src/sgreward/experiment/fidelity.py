"""How close a reproduction comes to the paper: Tables 4-7 scored, Figs. 3-4's claims checked.

The score (``summary.json``'s ``fidelity``) is computed from the run itself:

* ``reward_mae[design]``: the mean over the four branch actions of ``|our median reward -
  Table 5|`` (PrevSGR, PropSGR); the median, because PrevSGR's weighted average can
  explode where its weights nearly cancel;
* ``evaluation_mae[design]``: the mean over the six entries of Tables 6-7 that are not 0.5
  of ``|our mean M_E - the table|``;
* ``manual2_mae``: as ``reward_mae`` for Manual2 against Table 4;
* ``table4_exact``: Manual1's rewards equal Table 4 to 1e-9;
* ``score``: the mean of the four MAEs of the SGR designs, which ranks the readings
  (``configs/sweeps/reconstruction.toml``); lower is closer;
* ``claims`` of section 4.4 (Figs. 3-4), each true, false or None (a design not run):
  ``all_converge``: every design reaches the goal by its greedy path in >= 90% of the
  seeds and its mean actions over the last 100 trials are within 10% of its greedy path's
  length; ``manual_faster``: both manual designs reach a seed-mean of <= 20 actions per
  trial at an earlier trial than PropSGR (never reaching it counts as latest);
  ``prevsgr_deviates``: PrevSGR's greedy path is not the ideal one in >= 90% of the seeds;
  ``propsgr_ideal``: PropSGR's greedy path is the ideal one in >= 90% of the seeds.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from sgreward.experiment.paper import PAPER_EVALUATIONS, PAPER_REWARDS
from sgreward.experiment.settings import Readings

if TYPE_CHECKING:
    from sgreward.experiment.runner import ExperimentResult

__all__ = ["SGR_METHODS", "branch_tables", "claims", "fidelity", "first_at_most"]

SGR_METHODS = ("PrevSGR", "PropSGR")
#: A seed-mean of at most this many actions per trial counts as "reached" (Fig. 3).
FAST_ACTIONS = 20
#: The share of seeds a claim about learned paths needs.
MAJORITY = 0.9


def _r(x: float | np.floating[Any]) -> float:
    return round(float(x), 8)


def branch_tables(result: ExperimentResult, readings: Readings) -> dict[str, Any]:
    """Our Tables 4-7 under one reading: per design and label, reward statistics and ``M_E``.

    Returns:
        ``{design: {"rewards": {label: {mean, std, median, n}}, "evaluations": {label:
        {sensor: mean M_E}}}}``; a label without measurements is left out.
    """
    out: dict[str, Any] = {}
    for method in result.settings.methods:
        runs = result.by_method(method)
        rewards: dict[str, Any] = {}
        evaluations: dict[str, Any] = {}
        for label in result.settings.branches:
            probes = [r.branch_probes(readings).get(label) for r in runs]
            found = [p for p in probes if p is not None and p.rewards.size]
            if not found:
                continue
            values = np.concatenate([p.rewards for p in found])
            rewards[label] = {
                "mean": _r(values.mean()),
                "std": _r(values.std()),
                "median": _r(np.median(values)),
                "n": int(values.size),
            }
            ev = [p.evaluations for p in found if p.evaluations is not None]
            if ev:
                means = np.concatenate(ev).mean(axis=0)
                names = runs[0].sensor_names
                evaluations[label] = {n: _r(v) for n, v in zip(names, means, strict=True)}
        out[method] = {"rewards": rewards, "evaluations": evaluations}
    return out


def first_at_most(actions_mean: list[float], limit: float = FAST_ACTIONS) -> int | None:
    """The first trial (0-based) whose seed-mean actions are ``<= limit``, or None."""
    for trial, value in enumerate(actions_mean):
        if value <= limit:
            return trial
    return None


def claims(methods: dict[str, Any]) -> dict[str, bool | None]:
    """The four claims of section 4.4 from ``summary.json``'s per-design entries."""
    have = set(methods)
    out: dict[str, bool | None] = {}
    if {"Manual1", "Manual2", "PrevSGR", "PropSGR"} <= have:
        out["all_converge"] = all(
            s["converged"] and s["reached_goal_fraction"] >= MAJORITY for s in methods.values()
        )
    else:
        out["all_converge"] = None
    if {"Manual1", "Manual2", "PropSGR"} <= have:
        prop = first_at_most(methods["PropSGR"]["actions_per_trial_mean"])
        manual = [
            first_at_most(methods[m]["actions_per_trial_mean"]) for m in ("Manual1", "Manual2")
        ]
        out["manual_faster"] = all(t is not None and (prop is None or t < prop) for t in manual)
    else:
        out["manual_faster"] = None
    out["prevsgr_deviates"] = (
        methods["PrevSGR"]["ideal_path_fraction"] <= 1 - MAJORITY if "PrevSGR" in have else None
    )
    out["propsgr_ideal"] = (
        methods["PropSGR"]["ideal_path_fraction"] >= MAJORITY if "PropSGR" in have else None
    )
    return out


def _mae(pairs: list[tuple[float | None, float]]) -> float | None:
    """Mean absolute error; None if a value is missing (a reading that measured nothing)."""
    if not pairs or any(ours is None for ours, _ in pairs):
        return None
    return _r(np.mean([abs(float(ours) - paper) for ours, paper in pairs]))  # type: ignore[arg-type]


def fidelity(tables: dict[str, Any], methods: dict[str, Any]) -> dict[str, Any]:
    """The ``fidelity`` block of ``summary.json`` (see the module docstring).

    Args:
        tables: :func:`branch_tables` of the reading reported.
        methods: ``summary.json``'s per-design entries (for the claims).
    """
    reward_mae: dict[str, float | None] = {}
    evaluation_mae: dict[str, float | None] = {}
    for method in SGR_METHODS:
        if method not in tables:
            continue
        rewards = tables[method]["rewards"]
        evaluations = tables[method]["evaluations"]
        reward_mae[method] = _mae(
            [
                (rewards.get(label, {}).get("median"), paper)
                for label, paper in PAPER_REWARDS[method].items()
            ]
        )
        pairs: list[tuple[float | None, float]] = []
        for label, row in PAPER_EVALUATIONS[method].items():
            ours = evaluations.get(label)
            for k, paper in enumerate(row):
                if paper != 0.5:
                    pairs.append((None if ours is None else list(ours.values())[k], paper))
        evaluation_mae[method] = _mae(pairs)
    out: dict[str, Any] = {"reward_mae": reward_mae, "evaluation_mae": evaluation_mae}
    if "Manual2" in tables:
        rewards = tables["Manual2"]["rewards"]
        out["manual2_mae"] = _mae(
            [
                (rewards.get(label, {}).get("median"), p)
                for label, p in PAPER_REWARDS["Manual2"].items()
            ]
        )
    if "Manual1" in tables:
        rewards = tables["Manual1"]["rewards"]
        out["table4_exact"] = all(
            label in rewards
            and abs(rewards[label]["mean"] - paper) <= 1e-9
            and rewards[label]["std"] <= 1e-9
            for label, paper in PAPER_REWARDS["Manual1"].items()
        )
    parts = [*reward_mae.values(), *evaluation_mae.values()]
    complete = len(parts) == 4 and all(v is not None for v in parts)
    out["score"] = _r(np.mean([float(v) for v in parts if v is not None])) if complete else None
    out["claims"] = claims(methods)
    return out
