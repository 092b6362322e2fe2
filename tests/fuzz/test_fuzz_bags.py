"""The fixed-seed fuzz suite's bag and study families: mutated ROS 2 bags and search studies.

Each family runs in a child process (so its peak memory is its own: at most 1 GB), every
case under an alarm (a case still running after 20 s is a hang, and fails). A case ends in
a one-line :class:`~sgreward.errors.SGRError` naming the file, or in a correct result: for
a bag, finite blocks of the sensors' values (the undamaged bag's own blocks where its
bytes did not change) and finite rewards; for a study, one the search can continue
(every completed trial carrying this program's attributes, a new trial written and read
back). Anything else (another exception, a message of several lines, a hang) fails.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import math
import multiprocessing
import os
import resource
import shutil
import sqlite3
import struct
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_fuzz import COUNTS, REFUSED, SEED, Outcome

from _support import within
from sgreward.errors import SGRError

pytest.importorskip("rosbags")
pytest.importorskip("optuna")

#: Cases per family, and how many of them must hold a changed file (at least 500 bags and
#: 100 studies whose bytes differ from the ones written).
BAG_CASES = 560
STUDY_CASES = 130
MIN_MUTATED = {"bags": 500, "studies": 100}
#: Cases whose file differs from the one written, per family (counted in the child).
MUTATED = {"bags": 0, "studies": 0}
#: Seconds a case may take before it counts as a hang.
CASE_SECONDS = 20
#: Peak memory of a family's process, kB (ru_maxrss): 1 GB.
MAX_RSS_KB = 1 << 20


def _one_line(exc: SGRError, names: tuple[str, ...]) -> object:
    text = str(exc)
    assert "\n" not in text, f"a message of several lines: {text!r}"
    assert any(n in text for n in names), f"the message names no file: {text!r}"
    return REFUSED


def _peak_rss_kb() -> int:
    """This process's peak resident memory, kB: ``VmHWM``, which an ``exec`` resets.

    ``ru_maxrss`` is no measure here: Linux carries it across ``exec``, so a child spawned
    from a large pytest worker (under pytest-xdist, 1.2 GB) reports the worker's peak.
    """
    try:
        status = Path("/proc/self/status").read_text()
    except OSError:  # not Linux: the best there is
        return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
    line = next(row for row in status.splitlines() if row.startswith("VmHWM:"))
    return int(line.split()[1])


def _run_family(family: str, tmp: str) -> dict[str, Any]:
    """Run one family in this (child) process: its counts, failures and peak memory."""
    out = Outcome(family)
    cases = _bag_cases if family == "bags" else _study_cases
    for description, run in cases(Path(tmp)):

        def guarded(run: Callable[[], object] = run) -> object:
            with within(CASE_SECONDS):
                return run()

        out.case(description, guarded)
        if out.failures and not out.failures[-1].endswith("]"):
            out.failures[-1] += f" [{', '.join(_WHAT)}]"
            _WHAT.clear()
    rss = _peak_rss_kb()
    return {
        "cases": out.cases,
        "mutated": MUTATED[family],
        "refused": out.refused,
        "failures": out.failures,
        "rss": rss,
    }


def _in_child(family: str, tmp: Path) -> dict[str, Any]:
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=context) as pool:
        return pool.submit(_run_family, family, str(tmp)).result(timeout=600)


def _check(family: str, name: str, found: dict[str, Any]) -> None:
    COUNTS[name] = found["cases"]
    print(
        f"{family}: {found['cases']} cases, {found['mutated']} mutated, "
        f"{found['refused']} refused, peak {found['rss'] // 1024} MB"
    )
    assert not found["failures"], f"{len(found['failures'])} failures: {found['failures'][:5]}"
    share = found["refused"] / found["cases"]
    assert 0.05 < share < 0.95, f"{family}: {share:.0%} of the cases refused"
    assert found["rss"] < MAX_RSS_KB, f"peak memory {found['rss'] / 1024:.0f} MB"
    assert found["mutated"] >= MIN_MUTATED[family], found["mutated"]


# ----------------------------------------------------------------------------- bags
def _base_bags(tmp: Path) -> dict[str, Path]:
    from _support.bags import write_bag

    rows = np.random.default_rng([SEED, 40]).uniform(0.0, 5.0, (60, 3))
    labels = [f"a{k // 15}" for k in range(60)]
    return {
        storage: write_bag(tmp / f"base-{storage}", rows, storage, labels=labels)
        for storage in ("sqlite3", "mcap")
    }


def _data_file(bag: Path) -> Path:
    return next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))


def _mutate_bytes(rng: np.random.Generator, data: bytearray) -> str:
    if not data:
        data[:] = b"\0" * 8
    n = len(data)
    kind = int(rng.integers(7))
    if kind == 0:  # flipped bytes
        for at in rng.integers(0, n, int(rng.integers(1, 9))):
            data[at] ^= 1 << int(rng.integers(8))
        return "flips"
    if kind == 1:
        del data[int(rng.integers(0, n)) :]
        return "truncated"
    if kind == 2:
        at = int(rng.integers(0, n))
        data[at : at + int(rng.integers(1, 4096))] = b"\0" * len(data[at : at + 4096])
        return "zeroed range"
    if kind == 3:
        at = int(rng.integers(0, n))
        data[at:at] = bytes(rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8))
        return "inserted bytes"
    if kind == 4:  # a little-endian length or offset (an MCAP record's) set to a wild value
        at = int(rng.integers(0, max(1, n - 8)))
        value = int(rng.choice([0, 1, 2**31, 2**40, 2**63, 2**64 - 1, n, n + 1]))
        data[at : at + 8] = struct.pack("<Q", value % 2**64)
        return "wild u64"
    if kind == 5:  # the first bytes (headers, magic)
        for at in rng.integers(0, min(n, 120), int(rng.integers(1, 5))):
            data[at] = int(rng.integers(256))
        return "header bytes"
    data[:] = bytes(rng.integers(0, 256, int(rng.integers(0, 2048)), dtype=np.uint8))
    return "garbage"


_YAML_EDITS = [
    ("message_count: 60", "message_count: sixty"),
    ("message_count: 60", "message_count: -3"),
    ("message_count: 60", "message_count: 1.5"),
    ("type: sensor_msgs/msg/Imu", "type: my_msgs/msg/Nope"),
    ("version: 9", "version: 99"),
    ("storage_identifier: ", "storage_identifier: x"),
    ("relative_file_paths:", "relative_file_paths: 3"),
    ("  - message_count", "\t- message_count"),
    ("rosbag2_bagfile_information:", "rosbag2_bagfile_information: ["),
    ("name: /imu", "name: [/imu"),
    ("topic_metadata:", "topic_metadata: 7"),
    ("serialization_format: cdr", "serialization_format: json"),
]


def _mutate_metadata(rng: np.random.Generator, meta: Path) -> str:
    text = meta.read_text()
    kind = int(rng.integers(3))
    if kind == 0:
        old, new = _YAML_EDITS[int(rng.integers(len(_YAML_EDITS)))]
        meta.write_text(text.replace(old, new, 1))
        return f"yaml {new!r}"
    if kind == 1:
        meta.write_text(text[: int(rng.integers(0, len(text)))])
        return "yaml truncated"
    lines = text.split("\n")
    del lines[int(rng.integers(len(lines)))]
    meta.write_text("\n".join(lines))
    return "yaml line deleted"


def _replace(rng: np.random.Generator, path: Path) -> str:
    """A file of the bag replaced by something that is not a regular file, or removed."""
    kind = int(rng.integers(5))
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()
    if kind == 0:
        os.mkfifo(path)
    elif kind == 1:
        path.symlink_to("/dev/zero")
    elif kind == 2:
        path.mkdir()
    elif kind == 3:
        path.write_bytes(b"")
    return ["fifo", "/dev/zero", "directory", "empty", "removed"][kind]


def _bag_case(rng: np.random.Generator, base: dict[str, Path], tmp: Path, k: int) -> object:
    storage = str(rng.choice(["sqlite3", "mcap"]))
    bag = tmp / f"bag{k}"
    shutil.copytree(base[storage], bag)
    data = _data_file(bag)
    original = data.read_bytes()
    target: Path = bag
    if storage == "mcap" and rng.random() < 0.3:  # the .mcap file itself, without metadata
        target = data
    what = _WHAT
    what[:] = [storage, str(target)]
    for _ in range(int(rng.integers(1, 3))):
        roll = rng.random()
        if roll < 0.6:
            raw = bytearray(data.read_bytes()) if data.is_file() else bytearray()
            what.append(_mutate_bytes(rng, raw))
            if data.is_file():
                data.write_bytes(bytes(raw))
        elif roll < 0.85 and target == bag and (bag / "metadata.yaml").is_file():
            what.append(_mutate_metadata(rng, bag / "metadata.yaml"))
        elif roll < 0.93:
            what.append(
                _replace(
                    rng, data if target == data or rng.random() < 0.5 else bag / "metadata.yaml"
                )
            )
        else:
            what.append("unchanged")
    names = (str(bag),)
    unchanged = data.is_file() and not data.is_symlink() and data.read_bytes() == original
    metadata_ok = target == data or (base[storage] / "metadata.yaml").read_bytes() == (
        (bag / "metadata.yaml").read_bytes() if (bag / "metadata.yaml").is_file() else b""
    )
    MUTATED["bags"] += not (unchanged and metadata_ok)
    try:
        return _read_case(rng, target, storage, unchanged and metadata_ok, base[storage])
    except SGRError as exc:
        return _one_line(exc, names)


_REFERENCE: dict[tuple[str, int], list[np.ndarray]] = {}
#: The last case's storage, path and mutations (shown with a failure).
_WHAT: list[str] = []


def _blocks(path: Path, inputs: int, skip: bool) -> list[np.ndarray]:
    from _support.bags import STAMPED
    from sgreward.replay.bag import read_bag_blocks

    reader = read_bag_blocks(path, STAMPED, inputs_per_action=inputs, skip_bad=skip)
    return [block for block, _, _ in reader.blocks()]


def _read_case(
    rng: np.random.Generator, path: Path, storage: str, pristine: bool, base: Path
) -> object:
    from sgreward.replay.bag import inspect_bag

    how = int(rng.integers(10))
    if how < 2:
        for topic in inspect_bag(path):
            assert topic.count >= 0, topic
        return None
    inputs = int(rng.integers(1, 20))
    skip = bool(rng.random() < 0.5)
    if how == 2:  # through a generator: the rewards are finite
        import sgreward
        from _support.bags import STAMPED
        from sgreward.replay.bag import evaluate_bag

        gen = sgreward.RewardGenerator.from_config(sgreward.paper_config())
        for record in evaluate_bag(path, gen, STAMPED, inputs_per_action=inputs, skip_bad=skip):
            assert math.isfinite(record.result.reward), record
        return None
    blocks = _blocks(path, inputs, skip)
    for block in blocks:
        assert block.ndim == 2, block.shape
        assert block.shape[1] == 3, block.shape
        assert np.isfinite(block).all(), "a non-finite value was accepted"
    if pristine:  # the bytes did not change: the undamaged bag's own blocks
        key = (storage, inputs)
        if key not in _REFERENCE:
            _REFERENCE[key] = _blocks(base, inputs, False)
        assert len(blocks) == len(_REFERENCE[key])
        for a, b in zip(blocks, _REFERENCE[key], strict=True):
            np.testing.assert_array_equal(a, b)
    return None


def _bag_cases(tmp: Path) -> Iterator[tuple[str, Callable[[], object]]]:
    base = _base_bags(tmp)
    import sgreward
    from _support.bags import STAMPED
    from sgreward.replay.bag import evaluate_bag

    for inputs in (1, 7, 19):  # compile (or load) the kernels before any case's alarm
        gen = sgreward.RewardGenerator.from_config(sgreward.paper_config())
        list(evaluate_bag(base["mcap"], gen, STAMPED, inputs_per_action=inputs))
    rng = np.random.default_rng([SEED, 41])
    for k in range(BAG_CASES):
        yield f"bag #{k}", lambda k=k: _bag_case(rng, base, tmp, k)


def test_fuzz_bags(tmp_path: Path) -> None:
    _check("bags", "ROS 2 bags (mutated files, sqlite3 and MCAP)", _in_child("bags", tmp_path))


# --------------------------------------------------------------------------- studies
def _study_cases(tmp: Path) -> Iterator[tuple[str, Callable[[], object]]]:
    import optuna

    from _support.studies import TOY

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    from sgreward.sweep.search import load_search, search_digest
    from sgreward.sweep.study import open_study

    source = tmp / "toy.toml"
    source.write_text(TOY)
    spec = load_search(source)
    digest = search_digest(spec)
    base = tmp / "base"
    base.mkdir()
    study = open_study(optuna, base, digest, spec.source, spec.space, False)
    from _support.studies import our_trial

    for k in range(12):
        study.add_trial(our_trial(0.05 * k, ["run", "episode"][k % 2]))
    rng = np.random.default_rng([SEED, 42])
    for k in range(STUDY_CASES):
        yield (
            f"study #{k}",
            lambda k=k: _study_case(rng, optuna, tmp, base, spec, digest, k),
        )


_SQL = [
    "DELETE FROM study_user_attributes",
    "UPDATE study_user_attributes SET value_json = '\"0000\"' WHERE key = 'sgreward_search_digest'",
    "DELETE FROM trial_user_attributes WHERE trial_id = 3",
    "UPDATE trial_user_attributes SET value_json = '\"x\"' WHERE key = 'held'",
    "UPDATE trial_user_attributes SET value_json = '{}' WHERE key = 'results'",
    "UPDATE trial_values SET value = NULL",
    "UPDATE study_directions SET direction = 'MAXIMIZE'",
    "INSERT INTO study_directions (study_id, objective, direction) VALUES (1, 1, 'MINIMIZE')",
    "UPDATE trial_params SET param_name = 'rho'",
    "DROP TABLE trial_values",
    "CREATE TABLE notes (x TEXT)",
    "INSERT INTO studies (study_name) VALUES ('someone-else')",
    "UPDATE trials SET state = 'RUNNING' WHERE number = 2",
    "UPDATE version_info SET schema_version = 999",
    "UPDATE alembic_version SET version_num = 'zzz'",
    "UPDATE trial_params SET param_value = 7.0",
]


def _study_case(
    rng: np.random.Generator,
    optuna: Any,
    tmp: Path,
    base: Path,
    spec: Any,
    digest: str,
    k: int,
) -> object:
    from sgreward.sweep.study import open_study

    out = tmp / f"study{k}"
    shutil.copytree(base, out)
    path = out / "study.sqlite3"
    written = path.read_bytes()
    roll = int(rng.integers(10))
    if roll < 3:
        raw = bytearray(written)
        _mutate_bytes(rng, raw)
        path.write_bytes(bytes(raw))
    elif roll < 7:
        with contextlib.closing(sqlite3.connect(path)) as con, con:
            con.execute(_SQL[int(rng.integers(len(_SQL)))])
    elif roll < 9:
        _replace(rng, path)
    # else: the study as written, which must be accepted
    before = path.read_bytes() if path.is_file() and not path.is_symlink() else None
    MUTATED["studies"] += before != written
    try:
        study = open_study(optuna, out, digest, spec.source, spec.space, False)
    except SGRError as exc:
        if before is not None:
            assert path.read_bytes() == before, "a refused study file was written into"
        return _one_line(exc, (str(path),))
    for trial in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)):
        assert isinstance(trial.user_attrs["held"], int), trial.user_attrs  # what _report reads
        for entry in trial.user_attrs["results"].values():
            assert isinstance(entry["seeds_holding"], int)
    trial = study.ask()  # the search can continue: a trial written and read back
    value = trial.suggest_categorical("delta_scope", ["run", "episode"])
    study.tell(trial, 0.25)
    assert study.trials[-1].params == {"delta_scope": value}
    return None


def test_fuzz_studies(tmp_path: Path) -> None:
    _check("studies", "search studies (mutated SQLite files)", _in_child("studies", tmp_path))
