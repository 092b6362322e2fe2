"""A search's folder and study (sgreward.sweep.study): locked, tied to its search file, checked.

Studies are written here with Optuna directly (what a search would have written, or what
another program might), so no case runs an experiment unless it must: every refusal comes
before the first trial, in one line naming the file.
"""

from __future__ import annotations

import math
import sqlite3
from pathlib import Path
from typing import Any

import pytest

from sgreward.cli import main
from sgreward.experiment.fidelity import RESULTS
from sgreward.sweep import search as search_module
from sgreward.sweep.search import load_search, run_search, search_digest
from sgreward.sweep.study import DIGEST_ATTR, SOURCE_ATTR, STUDY_NAME, open_study

optuna = pytest.importorskip("optuna")
optuna.logging.set_verbosity(optuna.logging.WARNING)

from _support.studies import TOY, our_trial  # noqa: E402
from _support.studies import refused_in_one_line as _refused  # noqa: E402
from _support.studies import write_file as _file  # noqa: E402

OTHER = TOY.replace('delta_scope = ["run", "episode"]', "gamma_e = [0.01, 0.02]")


def _storage(out: Path) -> str:
    return f"sqlite:///{(out / 'study.sqlite3').resolve()}"


# ------------------------------------------------------- 8: the search file's digest
def test_a_study_of_another_search_file_is_refused_naming_both_unless_fresh(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    first = load_search(_file(tmp_path, "first.toml", OTHER))
    second = load_search(_file(tmp_path, "second.toml", TOY))
    study = open_study(optuna, out, search_digest(first), first.source, first.space, False)
    assert study.user_attrs[DIGEST_ATTR] == search_digest(first)
    assert study.user_attrs[SOURCE_ATTR] == first.source
    text = _refused(lambda: run_search(second, out, jobs=1, progress=False))
    assert str(tmp_path / "first.toml") in text
    assert str(tmp_path / "second.toml") in text
    assert "--fresh" in text
    argv = ["search", str(tmp_path / "second.toml"), "--out", str(out), "--jobs", "1"]
    assert main(argv) == 2
    assert "first.toml" in capsys.readouterr().err
    fresh = open_study(optuna, out, search_digest(second), second.source, second.space, True)
    assert fresh.user_attrs[DIGEST_ATTR] == search_digest(second)
    assert fresh.trials == []


def test_the_digest_follows_what_trials_measure_not_how_many_there_are(tmp_path: Path) -> None:
    spec = load_search(_file(tmp_path, "a.toml", TOY))
    more = load_search(_file(tmp_path, "b.toml", TOY.replace("trials = 2", "trials = 9")))
    seeds = load_search(_file(tmp_path, "c.toml", TOY.replace("seeds = 1\n", "seeds = 2\n", 1)))
    assert search_digest(spec) == search_digest(more)
    assert search_digest(spec) != search_digest(seeds)
    assert search_digest(spec) != search_digest(load_search(_file(tmp_path, "d.toml", OTHER)))


def test_a_search_resumes_its_own_study_and_fresh_restarts_it(tmp_path: Path) -> None:
    out = tmp_path / "out"
    spec = load_search(_file(tmp_path, "toy.toml", TOY.replace("trials = 2", "trials = 1")))
    report = run_search(spec, out, jobs=1, progress=False)
    assert len(report["screened"]) == 1
    again = run_search(spec, out, jobs=1, progress=False)  # the same search: resumed
    assert again["screened"] == report["screened"]
    other = load_search(_file(tmp_path, "other.toml", OTHER.replace("trials = 2", "trials = 1")))
    _refused(lambda: run_search(other, out, jobs=1, progress=False))
    restarted = run_search(other, out, fresh=True, jobs=1, progress=False)
    assert set(restarted["screened"][0]["values"]) == {"gamma_e"}


# --------------------------------------------------- 9: damaged or foreign study files
def _valid_study(out: Path) -> Path:
    spec = load_search(_file(out.parent, "toy.toml", TOY))
    study = open_study(optuna, out, search_digest(spec), spec.source, spec.space, False)
    for k in range(30):
        study.add_trial(our_trial(0.1 * k))
    return out / "study.sqlite3"


@pytest.mark.parametrize(
    ("damage", "expected"),
    [
        ("garbage", "not an SQLite database"),
        ("zeroed header", "not an SQLite database"),
        ("truncated", "damaged database"),
        ("directory", "not a regular file (a directory)"),
        ("fifo", "not a regular file (a FIFO"),
        ("unrelated sqlite", "not an Optuna study (measurements)"),
        ("other study", "another program (their-study)"),
    ],
)
def test_a_damaged_or_foreign_study_file_is_refused_and_left_as_it_was(
    tmp_path: Path, damage: str, expected: str
) -> None:
    import os

    out = tmp_path / "out"
    out.mkdir()
    path = _valid_study(out)
    data = path.read_bytes()
    if damage == "garbage":
        path.write_bytes(bytes(range(256)) * 64)
    elif damage == "zeroed header":
        path.write_bytes(b"\0" * 100 + data[100:])
    elif damage == "truncated":
        path.write_bytes(data[: len(data) // 2 + 7])
    elif damage in ("directory", "fifo"):
        path.unlink()
        path.mkdir() if damage == "directory" else os.mkfifo(path)
    elif damage == "unrelated sqlite":
        path.unlink()
        with sqlite3.connect(path) as con:
            con.execute("CREATE TABLE measurements (t REAL, v REAL)")
            con.execute("INSERT INTO measurements VALUES (1.0, 2.0)")
        con.close()
    else:
        optuna.create_study(study_name="their-study", storage=_storage(out))
    before = path.read_bytes() if path.is_file() else None
    spec = load_search(tmp_path / "toy.toml")
    text = _refused(lambda: run_search(spec, out, jobs=1, progress=False))
    assert str(path) in text
    assert expected in text
    if before is not None:
        assert path.read_bytes() == before  # nothing was written into it
    assert not (out / "runs").exists()  # no trial ran


# ---------------------------------------------------- 10: foreign Optuna studies
@pytest.mark.parametrize(
    ("kind", "expected"),
    [
        ("two objectives", "directions [minimize, minimize]"),
        ("maximize", "directions [maximize]"),
        ("no digest", "no search digest"),
        ("trial without attributes", "trial 0 lacks the results this program records"),
        ("trial of other parameters", "trial 0 has parameters ['rho'] outside [space]"),
    ],
)
def test_a_foreign_optuna_study_is_refused_before_the_first_trial(
    tmp_path: Path, kind: str, expected: str
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    spec = load_search(_file(tmp_path, "toy.toml", TOY))
    storage = _storage(out)
    if kind == "two objectives":
        optuna.create_study(study_name=STUDY_NAME, storage=storage, directions=["minimize"] * 2)
    elif kind == "maximize":
        optuna.create_study(study_name=STUDY_NAME, storage=storage, direction="maximize")
    else:
        study = optuna.create_study(study_name=STUDY_NAME, storage=storage)
        if kind != "no digest":
            study.set_user_attr(DIGEST_ATTR, search_digest(spec))
            study.set_user_attr(SOURCE_ATTR, spec.source)
        if kind == "trial of other parameters":
            study.add_trial(
                optuna.trial.create_trial(
                    params={"rho": 1.0},
                    distributions={"rho": optuna.distributions.FloatDistribution(0, 2)},
                    value=0.3,
                )
            )
        else:
            study.enqueue_trial({"delta_scope": "run"})
            study.optimize(lambda t: (t.suggest_categorical("delta_scope", ["run"]), 0.3)[1], 1)
    text = _refused(lambda: run_search(spec, out, jobs=1, progress=False))
    assert expected in text
    assert str(out / "study.sqlite3") in text
    assert not (out / "runs").exists()


def test_the_screen_is_bounded_by_trials_attempted_not_only_completed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def no_score(*args: Any, **kwargs: Any) -> dict[str, Any]:  # every trial fails
        results = {k: {"seeds_holding": 0} for k in RESULTS}
        return {"score": math.nan, "constraints": [0.0] * 8, "held": 0, "results": results}

    monkeypatch.setattr(search_module, "evaluate", no_score)
    spec = load_search(_file(tmp_path, "toy.toml", TOY))
    text = _refused(lambda: run_search(spec, tmp_path / "out", jobs=1, progress=False))
    assert "trial 0 did not complete" in text
