"""A search over the readings, on Optuna: the paper's results as constraints, the score as goal.

A search file is TOML::

    [search]
    config = "paper"         # the base config (as in a sweep file)
    trials = 60              # Optuna trials of the screen
    seeds = 3                # seeds of the screen: 0, 1, 2
    confirm_seeds = 10       # seeds of the confirmation
    confirm_top = 3          # candidates confirmed
    sampler_seed = 0

    [settings]               # ExperimentSettings fields, as in a sweep file
    probes = 10

    [space]                  # field = [choices] or {low, high[, log]}
    gamma_e = {low = 0.005, high = 0.05, log = true}
    delta_update = ["input", "action", "action_inputs"]
    "experiment.map" = ["paper", "detours-paved"]

Every field is one a sweep file can vary (:mod:`sgreward.sweep.spec`). Each Optuna trial is
one sweep cell whose tasks run on the sweep's pool (loky or Dask) and are cached under
``DIR/runs/tasks`` by the sweep's task keys, so a candidate met again, or confirmed on more
seeds, reruns nothing it already ran. The objective is the fidelity score
(:func:`~sgreward.experiment.fidelity.fidelity`, lower is closer); each of the eight results
(:data:`~sgreward.experiment.fidelity.RESULTS`) is a constraint ``needed - seeds holding <=
0`` (Optuna's ``Trial.set_constraint``). The study lives in ``DIR/study.sqlite3`` (inspect it with
``optuna-dashboard sqlite:///DIR/study.sqlite3``); a search that was stopped resumes where it
was: a trial cut short is run again with its values, and the ``k``-th completed trial is drawn
by a sampler seeded with ``sampler_seed + k`` from the ``k`` before it, so a resumed search
proposes what an uninterrupted one would have.

The folder is locked for the whole search (a second search on it is refused at once,
:func:`~sgreward._io.folder_lock`). The study keeps the search's digest
(:func:`search_digest`: base config, space, settings, seeds, methods) and is checked before
the first trial (:mod:`sgreward.sweep.study`): a study of another search file, another
program, or a damaged or foreign file in its place is refused in one line; ``fresh=True``
starts the study afresh (the cached tasks are kept: they are keyed by what they ran).
A search stops after at most ``trials x (1 + 20)`` attempts (refused combinations count),
so a study whose trials never complete cannot loop forever.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sgreward._io import folder_lock, write_atomic
from sgreward.config import read_toml
from sgreward.errors import ConfigError, SGRError
from sgreward.experiment.fidelity import RESULTS, rank_key, seeds_needed
from sgreward.experiment.report import summarize
from sgreward.sweep.run import run_sweep
from sgreward.sweep.spec import sweep_from_dict
from sgreward.sweep.study import open_study

__all__ = ["SearchSpec", "load_search", "run_search", "search_digest", "search_from_dict"]

_HEAD = (
    "config",
    "trials",
    "seeds",
    "confirm_seeds",
    "confirm_top",
    "sampler_seed",
    "methods",
    "start",
)
_MAX_TRIALS = 10_000
#: Refused (pruned) samples allowed per screened trial before a search gives up.
_MAX_REFUSED_PER_TRIAL = 20
#: The objective of a candidate whose tables could not be measured (a branch never probed).
_NO_SCORE = 1e6


@dataclass(frozen=True)
class SearchSpec:
    """A validated search file.

    Attributes:
        source: The file (None if built from a dict).
        base: The base config reference (``"paper"`` or a path).
        space: ``{field: choices (tuple) or (low, high, log) (dict)}``.
        settings: ``[settings]`` of every cell.
        trials: Optuna trials of the screen.
        seeds: Seeds of the screen.
        confirm_seeds: Seeds of the confirmation.
        confirm_top: How many candidates are confirmed.
        sampler_seed: Seed of the sampler.
        methods: The designs (default: all four, which the eight results need).
        start: Candidates to try first (Optuna's ``enqueue_trial``), each ``{field: value}``
            over some of the space's fields (the sampler draws the others).
    """

    source: str | None
    base: str
    space: dict[str, Any]
    settings: dict[str, Any]
    trials: int
    seeds: int
    confirm_seeds: int
    confirm_top: int
    sampler_seed: int
    methods: tuple[str, ...] | None
    start: tuple[dict[str, Any], ...] = ()


def _int(where: str, name: str, value: object, low: int, high: int) -> int:
    if type(value) is not int or not low <= value <= high:
        raise ConfigError(f"{where}: [search] {name} must be an integer in [{low}, {high}]")
    return value


def _dimension(where: str, name: str, raw: object) -> Any:
    if isinstance(raw, list) and raw:
        return tuple(raw)
    if isinstance(raw, Mapping) and {"low", "high"} <= set(raw) <= {"low", "high", "log"}:
        low, high, log = raw["low"], raw["high"], raw.get("log", False)
        ok = all(isinstance(v, int | float) and not isinstance(v, bool) for v in (low, high))
        if not ok or not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ConfigError(f"{where}: [space] {name!r}: need finite numbers low < high")
        if not isinstance(log, bool) or (log and low <= 0):
            raise ConfigError(f"{where}: [space] {name!r}: log = true needs low > 0")
        return {"low": float(low), "high": float(high), "log": log}
    raise ConfigError(f"{where}: [space] {name!r}: give [choices] or {{low, high[, log]}}")


def _start(where: str, raw: object, space: Mapping[str, Any]) -> tuple[dict[str, Any], ...]:
    if not isinstance(raw, list) or not all(isinstance(c, Mapping) for c in raw):
        raise ConfigError(f"{where}: [search] start must be a list of {{field = value}} tables")
    for candidate in raw:
        unknown = sorted(set(candidate) - set(space))
        if unknown:
            raise ConfigError(f"{where}: [search] start: {unknown} are not fields of [space]")
    return tuple(dict(c) for c in raw)


def search_from_dict(data: Mapping[str, Any], source: str | None = None) -> SearchSpec:
    """Validate a parsed search document (layout in the module docstring).

    Raises:
        ConfigError: Naming the file, the table and the field of the first problem.
    """
    where = source or "search"
    unknown = sorted(set(data) - {"search", "settings", "space"})
    if unknown:
        raise ConfigError(f"{where}: unknown table(s) {unknown}; use [search], [settings], [space]")
    head, settings, space = (data.get(k, {}) for k in ("search", "settings", "space"))
    for name, table in (("search", head), ("settings", settings), ("space", space)):
        if not isinstance(table, Mapping):
            raise ConfigError(f"{where}: [{name}] must be a table")
    bad = sorted(set(head) - set(_HEAD))
    if bad:
        raise ConfigError(
            f"{where}: [search]: unknown field(s) {bad} (allowed: {', '.join(_HEAD)})"
        )
    if not space:
        raise ConfigError(f"{where}: [space] is empty: name at least one field to search")
    methods = head.get("methods")
    spec = SearchSpec(
        source=source,
        base=str(head.get("config", "paper")),
        space={str(k): _dimension(where, str(k), v) for k, v in space.items()},
        settings=dict(settings),
        trials=_int(where, "trials", head.get("trials", 40), 1, _MAX_TRIALS),
        seeds=_int(where, "seeds", head.get("seeds", 3), 1, 1000),
        confirm_seeds=_int(where, "confirm_seeds", head.get("confirm_seeds", 10), 1, 1000),
        confirm_top=_int(where, "confirm_top", head.get("confirm_top", 3), 0, 100),
        sampler_seed=_int(where, "sampler_seed", head.get("sampler_seed", 0), 0, 2**31 - 1),
        methods=None if methods is None else tuple(methods),
        start=_start(where, head.get("start", []), space),
    )
    for candidate in spec.start:
        _cell_spec(spec, candidate, 1)
    # Every choice must make a valid cell with the base, or with some choice of one other
    # field (delta_scope = "action" needs delta_update = "input"): checked before any work.
    for field, dim in spec.space.items():
        values = dim if isinstance(dim, tuple) else (dim["low"], dim["high"])
        for value in values:
            _check_choice(spec, field, value)
    return spec


def _check_choice(spec: SearchSpec, field: str, value: Any) -> None:
    try:
        _cell_spec(spec, {field: value}, 1)
        return
    except ConfigError as first:
        for other, dim in spec.space.items():
            if other == field or not isinstance(dim, tuple):
                continue
            for choice in dim:
                with contextlib.suppress(ConfigError):
                    _cell_spec(spec, {field: value, other: choice}, 1)
                    return
        raise first from None


def load_search(path: str | Path) -> SearchSpec:
    """Read and validate a search file.

    Raises:
        ConfigError: If the file cannot be read or is invalid, naming it.
    """
    return search_from_dict(read_toml(path), source=str(path))


def search_digest(spec: SearchSpec) -> str:
    """SHA-256 of what a search's trials measure: base config, space, settings, seeds, methods.

    Not the number of trials nor the confirmation: a search resumed with more trials, or
    confirmed on more seeds, continues its study.
    """
    what = {
        "config": spec.base,
        "space": spec.space,
        "settings": spec.settings,
        "seeds": spec.seeds,
        "methods": spec.methods,
    }
    return hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()


def _cell_spec(spec: SearchSpec, values: Mapping[str, Any], seeds: int) -> Any:
    """The one-cell sweep of ``values`` at ``seeds`` seeds."""
    head: dict[str, Any] = {"config": spec.base, "seeds": seeds}
    if spec.methods is not None:
        head["methods"] = list(spec.methods)
    doc = {"sweep": head, "settings": spec.settings, "vary": {k: [v] for k, v in values.items()}}
    try:
        return sweep_from_dict(doc, source=spec.source)
    except SGRError as exc:  # a map that does not exist, say
        raise ConfigError(f"{spec.source or 'search'}: [space]: {exc}") from None


def evaluate(
    spec: SearchSpec, values: Mapping[str, Any], seeds: int, out: Path, **backend: Any
) -> dict[str, Any]:
    # ``backend``: ``backend``, ``jobs``, ``scheduler`` and ``progress`` of run_sweep
    """Run one candidate on ``seeds`` seeds (cached tasks are reused) and score it.

    Returns:
        ``{"score", "results" (per result: seeds holding, seeds, holds), "held",
        "constraints"}``; the constraints are ``seeds_needed(seeds) - holding`` per result.
    """
    sweep = _cell_spec(spec, values, seeds)
    result = run_sweep(sweep, out / "runs", allow_changed=True, **backend)
    summary = summarize(result.experiment(sweep.cells[0]))
    fid = summary["fidelity"]
    need = seeds_needed(seeds)
    constraints = [float(need - r["seeds_holding"]) for r in fid["results"].values()]
    score = fid["score"]
    return {
        "score": _NO_SCORE if score is None else float(score),
        "results": fid["results"],
        "held": fid["results_held"],
        "constraints": constraints,
        "reward_mae": fid["reward_mae"],
        "evaluation_mae": fid["evaluation_mae"],
    }


def _suggest(trial: Any, space: Mapping[str, Any]) -> dict[str, Any]:
    values: dict[str, Any] = {}
    for field, dim in space.items():
        if isinstance(dim, tuple):
            values[field] = trial.suggest_categorical(field, list(dim))
        else:
            values[field] = trial.suggest_float(field, dim["low"], dim["high"], log=dim["log"])
    return values


def _import_optuna() -> Any:
    try:
        import optuna
    except ImportError:
        raise ConfigError(
            "the search needs Optuna: pip install 'sgreward[optuna]'", field="optuna"
        ) from None
    return optuna


def _rank_key(entry: Mapping[str, Any]) -> tuple[int, float]:
    """Most results held first, then the lowest score (:func:`rank_key`)."""
    return rank_key(entry["held"], entry["score"])


def run_search(
    spec: SearchSpec,
    out: str | Path,
    on_trial: Callable[[str], None] | None = None,
    fresh: bool = False,
    **backend: Any,
) -> dict[str, Any]:
    """Screen ``spec.trials`` candidates on Optuna, confirm the best, write the report.

    Args:
        spec: The search (:func:`load_search`).
        out: The folder: ``study.sqlite3``, ``runs/`` (the cached tasks), ``search.json``
            and ``search.md``; locked while the search runs.
        on_trial: Called with one line per finished trial and confirmation.
        fresh: Start the study afresh if it holds another search's trials.
        **backend: ``backend``, ``jobs``, ``scheduler`` and ``progress`` (the bar) of
            :func:`~sgreward.sweep.run_sweep`.

    Returns:
        The content of ``search.json``: every screened trial, the confirmed candidates and
        the chosen one (all eight results held over the confirmation seeds and the best
        score; else the most results held, ties by score).

    Raises:
        ConfigError: If the folder is in use by another run, its study is not this
            search's (:mod:`sgreward.sweep.study`), or the trials do not complete.
    """
    optuna = _import_optuna()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with folder_lock(out):
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        study = open_study(optuna, out, search_digest(spec), spec.source, spec.space, fresh)
        try:
            _screen(optuna, spec, study, out, on_trial, backend)
            return _report(spec, study, out, backend, on_trial)
        except Exception as exc:
            if not type(exc).__module__.startswith("sqlalchemy"):
                raise
            detail = " ".join(str(exc).split())[:300]  # the study file failed mid-search
            raise ConfigError(f"{out / 'study.sqlite3'}: the study failed: {detail}") from None


def _screen(
    optuna: Any,
    spec: SearchSpec,
    study: Any,
    out: Path,
    on_trial: Callable[[str], None] | None,
    backend: Mapping[str, Any],
) -> None:
    """Run trials until ``spec.trials`` are complete (or the attempts' bound is reached)."""
    for candidate in spec.start:  # tried first, once (kept in the study on a resume)
        study.enqueue_trial(candidate, skip_if_exists=True)
    for stale in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study.tell(stale.number, state=optuna.trial.TrialState.FAIL)
        study.enqueue_trial(stale.params, skip_if_exists=False)  # rerun what a stop cut short

    def objective(trial: Any) -> float:
        values = _suggest(trial, spec.space)
        try:
            scored = evaluate(spec, values, spec.seeds, out, **backend)
        except ConfigError as exc:  # a combination the config refuses: not a candidate
            trial.set_user_attr("refused", str(exc))
            raise optuna.TrialPruned(str(exc)) from None
        for key, value in zip(RESULTS, scored["constraints"], strict=True):
            trial.set_constraint(key, value)  # feasible where <= 0
        for key in ("held", "results"):
            trial.set_user_attr(key, scored[key])
        return float(scored["score"])

    done, refused = optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED
    attempts = 0
    bound = spec.trials * (1 + _MAX_REFUSED_PER_TRIAL)  # attempted in this call
    while len(study.get_trials(deepcopy=False, states=(done,))) < spec.trials:
        # seeded by the trials finished so far: a trial cut short by a stop is rerun with its
        # own values (enqueued above), and the next one is drawn as without the stop
        count = len(study.get_trials(deepcopy=False, states=(done, refused)))
        pruned = len(study.get_trials(deepcopy=False, states=(refused,)))
        if pruned > _MAX_REFUSED_PER_TRIAL * spec.trials or attempts >= bound:
            raise ConfigError(
                f"{spec.source or 'search'}: {pruned} sampled combinations were refused by "
                f"the config ({attempts} trials attempted by this run); narrow [space] to "
                "combinations it accepts"
            )
        study.sampler = optuna.samplers.TPESampler(
            seed=spec.sampler_seed + count, n_startup_trials=10
        )
        finished: list[Any] = []  # the trial this call ran (enqueued ones have later numbers)
        study.optimize(objective, n_trials=1, callbacks=[_collect_into(finished)])
        attempts += 1
        last = finished[0] if finished else None
        if last is None or last.state not in (done, refused):
            reason = "" if last is None else last.system_attrs.get("fail_reason", "")
            raise ConfigError(
                f"{out / 'study.sqlite3'}: trial {'?' if last is None else last.number} "
                f"did not complete ({' '.join(str(reason).split())[:200] or 'no reason'}); "
                "the study is not one this program can continue: use another --out or --fresh"
            )
        if on_trial is not None and last.value is not None:
            on_trial(
                f"trial {last.number}: score {last.value:.4f}, "
                f"{last.user_attrs.get('held', 0)} of 8 results held, {last.params}"
            )


def _collect_into(finished: list[Any]) -> Callable[[Any, Any], None]:
    """An Optuna callback that appends each finished trial to ``finished``."""

    def collect(_study: Any, trial: Any) -> None:
        finished.append(trial)

    return collect


def _report(
    spec: SearchSpec,
    study: Any,
    out: Path,
    backend: Mapping[str, Any],
    on_trial: Callable[[str], None] | None,
) -> dict[str, Any]:
    import optuna

    screened = [
        {
            "number": t.number,
            "values": t.params,
            "score": t.value,
            "held": t.user_attrs["held"],
            "results": {k: r["seeds_holding"] for k, r in t.user_attrs["results"].items()},
        }
        for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    ]
    screened.sort(key=_rank_key)
    confirmed: list[dict[str, Any]] = []
    seen: list[dict[str, Any]] = []
    for entry in screened:
        if len(confirmed) >= spec.confirm_top:
            break
        if entry["values"] in seen:
            continue
        seen.append(entry["values"])
        scored = evaluate(spec, entry["values"], spec.confirm_seeds, out, **backend)
        confirmed.append({"values": entry["values"], "screen": entry["number"], **scored})
        if on_trial is not None:
            on_trial(f"confirmed trial {entry['number']}: {scored['held']} of 8, {scored['score']}")
    confirmed.sort(key=_rank_key)
    report = {
        "space": {k: list(v) if isinstance(v, tuple) else v for k, v in spec.space.items()},
        "seeds": spec.seeds,
        "confirm_seeds": spec.confirm_seeds,
        "screened": screened,
        "confirmed": confirmed,
        "chosen": confirmed[0] if confirmed else None,
    }
    text = json.dumps(report, indent=2, default=str) + "\n"
    write_atomic(out / "search.json", text.encode())
    write_atomic(out / "search.md", search_markdown(report).encode())
    return report


def _row(values: Mapping[str, Any], fields: list[str]) -> str:
    def show(v: Any) -> str:
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    return " | ".join(show(values.get(f, "")) for f in fields)


def search_markdown(report: Mapping[str, Any]) -> str:
    """``search.md``: the confirmed candidates, then the screened trials, best first."""
    fields = list(report["space"])
    keys = list(RESULTS)
    head = f"| {' | '.join(fields)} | results held | score | {' | '.join(keys)} |"
    rule = "|" + "---|" * (len(fields) + 2 + len(keys))
    lines = ["# Search of the readings", ""]
    lines += [f"Confirmed on {report['confirm_seeds']} seeds (results: seeds holding):", ""]
    lines += [head, rule]
    for c in report["confirmed"]:
        counts = " | ".join(str(c["results"][k]["seeds_holding"]) for k in keys)
        lines.append(f"| {_row(c['values'], fields)} | {c['held']} | {c['score']:.4f} | {counts} |")
    lines += ["", f"Screened on {report['seeds']} seeds, best first:", "", head, rule]
    for t in report["screened"]:
        counts = " | ".join(str(t["results"][k]) for k in keys)
        lines.append(f"| {_row(t['values'], fields)} | {t['held']} | {t['score']:.4f} | {counts} |")
    return "\n".join(lines) + "\n"
