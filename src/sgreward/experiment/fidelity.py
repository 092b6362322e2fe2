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
* ``results``: the eight results section 4.4 reports (:data:`RESULTS`), each counted per
  seed (:func:`results`) and holding where it holds in at least :data:`HOLDS` of the seeds;
* ``claims``: the four claims of earlier versions (kept for one version).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from sgreward.experiment._paper import PAPER_EVALUATIONS, PAPER_REWARDS
from sgreward.experiment.settings import Interpretation

if TYPE_CHECKING:
    from sgreward.experiment.runner import ExperimentResult, RunResult

__all__ = [
    "HOLDS",
    "RESULTS",
    "SGR_METHODS",
    "branch_tables",
    "claims",
    "fidelity",
    "first_at_most",
    "rank_key",
    "results",
    "seed_record",
    "seeds_needed",
]

SGR_METHODS = ("PrevSGR", "PropSGR")
#: A seed-mean of at most this many actions per trial counts as "reached" (Fig. 3).
FAST_ACTIONS = 20
#: The share of seeds a claim about learned paths needs.
MAJORITY = 0.9
#: The share of seeds in which one of :data:`RESULTS` must hold for it to hold (8 of 10).
HOLDS = 0.8
#: Trials averaged when a run's convergence trial is found (:func:`seed_record`).
CONVERGENCE_WINDOW = 10
#: A late mean within this fraction of the greedy path's length counts as converged.
CONVERGED_WITHIN = 0.1

#: The eight results of section 4.4 (Table 5, Figs. 3-4), as :func:`results` tests them.
RESULTS: dict[str, str] = {
    "R1": "PropSGR rates ((5,b),down) above ((3,b),up)",
    "R2": "PropSGR rates ((3,f),up) above ((5,f),down)",
    "R3": "PrevSGR rates ((3,b),up) above ((5,b),down)",
    "R4": "PrevSGR rates ((3,f),up) above ((5,f),down)",
    "R5": "every design converges",
    "R6": "the manual designs converge faster than PropSGR",
    "R7": "PropSGR, Manual1 and Manual2 learn the ideal path",
    "R8": "PrevSGR converges to a path that reaches the goal and is not the ideal one",
}
#: R1-R4: (design, the label rated higher, the label rated lower).
_RANKINGS = {
    "R1": ("PropSGR", "((5,b),down)", "((3,b),up)"),
    "R2": ("PropSGR", "((3,f),up)", "((5,f),down)"),
    "R3": ("PrevSGR", "((3,b),up)", "((5,b),down)"),
    "R4": ("PrevSGR", "((3,f),up)", "((5,f),down)"),
}


def _r(x: float | np.floating[Any]) -> float:
    return round(float(x), 8)


def branch_tables(result: ExperimentResult, readings: Interpretation) -> dict[str, Any]:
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


#: The designs each result is tested on.
_NEEDS: dict[str, tuple[str, ...]] = {
    **{key: (design,) for key, (design, _, _) in _RANKINGS.items()},
    "R5": ("Manual1", "Manual2", "PrevSGR", "PropSGR"),
    "R6": ("Manual1", "Manual2", "PropSGR"),
    "R7": ("Manual1", "Manual2", "PropSGR"),
    "R8": ("PrevSGR",),
}


def seed_record(run: RunResult, readings: Interpretation) -> dict[str, Any]:
    """What :func:`results` needs of one run, for ``summary.json``'s ``per_seed``.

    ``converged``: the greedy path reaches the goal and the mean actions of the last 100
    trials are within :data:`CONVERGED_WITHIN` of its length; ``converged_at``: the first
    trial from which the mean of :data:`CONVERGENCE_WINDOW` trials is at most
    :data:`FAST_ACTIONS` actions (None: never); ``branch_means``: the mean probe reward per
    branch label under ``readings``.
    """
    actions = run.actions.astype(float)
    late = float(actions[-min(100, actions.size) :].mean())
    length = len(run.greedy_path) - 1
    window = min(CONVERGENCE_WINDOW, actions.size)
    means = np.convolve(actions, np.ones(window) / window, mode="valid")
    hits = np.flatnonzero(means <= FAST_ACTIONS)
    probes = run.branch_probes(readings)
    return {
        "reached_goal": bool(run.reached_goal),
        "ideal": bool(run.ideal),
        "converged": bool(run.reached_goal) and abs(late - length) <= CONVERGED_WITHIN * length,
        "converged_at": int(hits[0]) if hits.size else None,
        "branch_means": {
            label: _r(p.rewards.mean()) for label, p in probes.items() if p.rewards.size
        },
    }


def _later(a: int | None, b: int | None) -> bool:
    """Whether convergence trial ``b`` is strictly later than ``a`` (None: never, latest)."""
    return a is not None and (b is None or a < b)


def _seed_holds(key: str, seed: str, methods: dict[str, Any]) -> bool | None:
    """Whether result ``key`` holds in one seed (None: a design it needs was not run)."""
    rec = {m: v["per_seed"].get(seed) for m, v in methods.items() if "per_seed" in v}
    need = _NEEDS[key]
    if any(rec.get(m) is None for m in need):
        return None
    if key in _RANKINGS:
        design, high, low = _RANKINGS[key]
        means = rec[design]["branch_means"]
        return high in means and low in means and bool(means[high] > means[low])
    if key == "R5":
        return all(rec[m]["converged"] for m in need)
    if key == "R6":
        prop = rec["PropSGR"]["converged_at"]
        return all(_later(rec[m]["converged_at"], prop) for m in ("Manual1", "Manual2"))
    if key == "R7":
        return all(rec[m]["ideal"] for m in need)
    prev = rec["PrevSGR"]
    return bool(prev["converged"] and not prev["ideal"])


def seeds_needed(seeds: int) -> int:
    """The seeds of ``seeds`` in which a result must hold for it to hold (:data:`HOLDS`)."""
    return math.ceil(HOLDS * seeds - 1e-9)


def results(methods: dict[str, Any], seeds: list[int]) -> dict[str, Any]:
    """The eight results of :data:`RESULTS`, each counted over the seeds.

    Args:
        methods: ``summary.json``'s per-design entries (with their ``per_seed`` records).
        seeds: The run's seeds.

    Returns:
        ``{key: {"result", "seeds_holding", "seeds", "holds"}}``; ``holds`` is True where
        the result holds in at least :data:`HOLDS` of the seeds, None where a design it
        needs was not run.
    """
    out: dict[str, Any] = {}
    for key, text in RESULTS.items():
        per_seed = [_seed_holds(key, str(seed), methods) for seed in seeds]
        known = [v for v in per_seed if v is not None]
        count = int(sum(known))
        holds = None if len(known) < len(per_seed) else count >= seeds_needed(len(seeds))
        out[key] = {"result": text, "seeds_holding": count, "seeds": len(seeds), "holds": holds}
    return out


def rank_key(results_held: int, score: float) -> tuple[int, float]:
    """The key that ranks readings for the default (sort ascending).

    The most of the eight :data:`RESULTS` held first, ties by the lowest fidelity score
    (docs/reproducing.md, "How we read the paper").
    """
    return (-int(results_held), float(score))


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


def fidelity(
    tables: dict[str, Any], methods: dict[str, Any], seeds: list[int] | None = None
) -> dict[str, Any]:
    """The ``fidelity`` block of ``summary.json`` (see the module docstring).

    Args:
        tables: :func:`branch_tables` of the reading reported.
        methods: ``summary.json``'s per-design entries (for the results and claims).
        seeds: The run's seeds (for :func:`results`; None: no results).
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
    if seeds is not None:
        out["results"] = results(methods, seeds)
        held = [v["holds"] for v in out["results"].values()]
        out["results_held"] = int(sum(bool(h) for h in held))
    out["claims"] = claims(methods)
    return out
