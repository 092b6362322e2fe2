"""The Optuna study of a search (``DIR/study.sqlite3``), checked before it is used.

A search writes into one study file only if it is a study of this program and of this
search: :func:`check_study_file` refuses, unopened by Optuna, anything else in its place
(a directory, a FIFO, a file that is not an SQLite database, a damaged one, an SQLite
database with tables or studies that are not this program's); :func:`open_study` then
refuses a study whose directions are not one minimized score, whose trials lack the
attributes this program records, or that another search file wrote (the search's digest
is stored in the study, :data:`DIGEST_ATTR`, with the file's name): the message names
both files, and ``fresh=True`` (``sgreward search --fresh``) starts the study afresh.
Every refusal is one :class:`~sgreward.errors.ConfigError` line naming the file.
"""

from __future__ import annotations

import contextlib
import math
import sqlite3
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from sgreward._io import check_regular
from sgreward.errors import ConfigError, SensorInputError
from sgreward.experiment.fidelity import RESULTS

__all__ = ["DIGEST_ATTR", "SOURCE_ATTR", "STUDY_FILE", "STUDY_NAME", "check_study_file"]

#: The study's file in a search's folder, and its name in the file.
STUDY_FILE = "study.sqlite3"
STUDY_NAME = "sgreward-search"
#: The study's user attributes: the search's digest and the search file that wrote it.
DIGEST_ATTR = "sgreward_search_digest"
SOURCE_ATTR = "sgreward_search_file"
#: The tables Optuna's RDB storage creates (a database with others is not a study).
OPTUNA_TABLES = frozenset(
    {
        "alembic_version",
        "studies",
        "study_directions",
        "study_system_attributes",
        "study_user_attributes",
        "trial_heartbeats",
        "trial_intermediate_values",
        "trial_params",
        "trial_system_attributes",
        "trial_user_attributes",
        "trial_values",
        "trials",
        "version_info",
    }
)
_MAGIC = b"SQLite format 3\x00"
_AWAY = "move it away or use another --out"


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text[:300]


def check_study_file(path: Path) -> None:
    """Refuse ``path`` unless it is absent, empty, or an Optuna database of this program.

    Read with SQLite alone (read-only), so that Optuna, which creates missing tables,
    never writes into a file that is refused: an Optuna database has all of
    :data:`OPTUNA_TABLES` and no other, one row of ``version_info``, and no study but
    :data:`STUDY_NAME`.

    Raises:
        ConfigError: Naming the file and what it is instead (a directory, not SQLite,
            damaged, another program's tables or studies).
    """
    if not (path.exists() or path.is_symlink()):
        return
    try:
        size = check_regular(path, f"a search's study is an SQLite file: {_AWAY}")
    except SensorInputError as exc:
        raise ConfigError(str(exc), field="out") from None
    if size == 0:  # created, then stopped before the first table: a new study
        return
    with path.open("rb") as fh:
        head = fh.read(len(_MAGIC))
    if head != _MAGIC:
        raise ConfigError(
            f"{path}: not an SQLite database (damaged, or another file); {_AWAY}", field="out"
        )
    try:
        con = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            check = con.execute("PRAGMA quick_check").fetchone()
            if check is None or check[0] != "ok":
                raise sqlite3.DatabaseError(f"quick_check: {check and check[0]}")
            tables = {
                r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")
            }
            studies, versions = set(), 1
            if tables == OPTUNA_TABLES:
                studies = {r[0] for r in con.execute("SELECT study_name FROM studies")}
                versions = con.execute("SELECT count(*) FROM version_info").fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error as exc:
        raise ConfigError(f"{path}: a damaged database: {_one_line(exc)}; {_AWAY}") from None
    foreign = sorted(tables - OPTUNA_TABLES)
    lacking = sorted(OPTUNA_TABLES - tables) if tables else []
    if foreign or lacking or versions != 1:  # Optuna would create or fill them: a write
        shown = ", ".join(foreign[:5]) or f"no {', '.join(lacking[:3])} table"
        if not foreign and not lacking:
            shown = f"{versions} rows in version_info"
        raise ConfigError(
            f"{path}: an SQLite database that is not an Optuna study ({shown}); {_AWAY}",
            field="out",
        )
    others = sorted(str(s) for s in studies - {STUDY_NAME})
    if others:
        raise ConfigError(
            f"{path}: holds Optuna studies of another program ({', '.join(others[:5])}); {_AWAY}",
            field="out",
        )


def open_study(
    optuna: Any, out: Path, digest: str, source: str | None, space: Iterable[str], fresh: bool
) -> Any:
    """The search's study in ``out``, created or checked (see the module docstring).

    Args:
        optuna: The ``optuna`` module.
        out: The search's folder.
        digest: The search's digest (:func:`sgreward.sweep.search.search_digest`).
        source: The search file, for the messages.
        space: The searched fields.
        fresh: Delete the study of another search (or of no recorded search) first.

    Raises:
        ConfigError: If the file or the study is not this program's or this search's.
    """
    path = out / STUDY_FILE
    check_study_file(path)
    storage = f"sqlite:///{path.resolve()}"
    name = source or "search"
    try:
        if fresh:
            with contextlib.suppress(KeyError):  # KeyError: nothing to delete
                optuna.delete_study(study_name=STUDY_NAME, storage=storage)
        try:
            study = optuna.load_study(study_name=STUDY_NAME, storage=storage)
        except KeyError:
            study = optuna.create_study(
                study_name=STUDY_NAME, storage=storage, direction="minimize"
            )
        check_study(optuna, study, path, digest, name, set(space))
    except ConfigError:
        raise
    except Exception as exc:  # SQLAlchemy's errors on a database Optuna cannot use
        raise ConfigError(f"{path}: cannot use the study: {_one_line(exc)}; {_AWAY}") from None
    return study


def check_study(
    optuna: Any, study: Any, path: Path, digest: str, source: str, space: set[str]
) -> None:
    """Refuse a study of other directions, trials or search; record the digest in a new one.

    Raises:
        ConfigError: Naming the study file, the trial or both search files.
    """
    directions = list(study.directions)
    if directions != [optuna.study.StudyDirection.MINIMIZE]:
        shown = ", ".join(d.name.lower() for d in directions)
        raise ConfigError(
            f"{path}: a study with directions [{shown}]; a search minimizes one score "
            f"(not a study of this program): {_AWAY}",
            field="out",
        )
    attrs = study.user_attrs
    trials = study.get_trials(deepcopy=False)
    stored = attrs.get(DIGEST_ATTR)
    if stored is None and trials:
        raise ConfigError(
            f"{path}: {len(trials)} trials but no search digest (not written by this "
            f"program's search); {_AWAY}, or --fresh to start {source} afresh there",
            field="out",
        )
    if stored is not None and stored != digest:
        raise ConfigError(
            f"{path}: a study of search file {attrs.get(SOURCE_ATTR)} (digest {stored!s:.12}), "
            f"not of {source} ({digest:.12}); use another --out, or --fresh to start {source} "
            "afresh there",
            field="out",
        )
    for trial in trials:
        problem = _trial_problem(optuna, trial, space)
        if problem is not None:
            raise ConfigError(
                f"{path}: trial {trial.number} {problem} (not a trial of this program); {_AWAY}",
                field="out",
            )
    if stored is None:
        study.set_user_attr(DIGEST_ATTR, digest)
        study.set_user_attr(SOURCE_ATTR, source)


def _trial_problem(optuna: Any, trial: Any, space: set[str]) -> str | None:
    """What is wrong with a stored trial, or None."""
    unknown = sorted(set(trial.params) - space)
    if unknown:
        return f"has parameters {unknown} outside [space]"
    if trial.state != optuna.trial.TrialState.COMPLETE:
        return None
    value, attrs = trial.value, trial.user_attrs
    if not isinstance(value, float) or not math.isfinite(value):
        return f"has the value {value!r}, not a finite score"
    held, results = attrs.get("held"), attrs.get("results")
    if type(held) is not int or not isinstance(results, Mapping) or set(results) != set(RESULTS):
        return "lacks the results this program records (user attributes held, results)"
    for key, entry in results.items():
        count = entry.get("seeds_holding") if isinstance(entry, Mapping) else None
        if type(count) is not int:
            return f"has no seeds_holding count for {key}"
    return None
