"""Saved generator files (issue 24, item 1): a schema that no file can get past unchecked.

Every damaged, truncated, inflated or inconsistent file must raise ``SavedStateError``
naming the file and the member; a file that loads must run to finite rewards in range.
The mutation campaign at the bottom is the suite's small, fixed-seed version of a larger
run made by hand (``python tests/core/test_savefile.py 5000``, each file in a subprocess).
"""

from __future__ import annotations

import io
import json
import math
import os
import signal
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import sgreward
from _support import random_blocks
from sgreward import RewardGenerator, SensorSpec
from sgreward.core.predictors import PredictorSpec
from sgreward.errors import ConfigError, SavedStateError

SEED = 20261218


def warm(config: sgreward.SGRConfig | None = None, actions: int = 6) -> RewardGenerator:
    gen = RewardGenerator.from_config(config or sgreward.paper_config())
    for block in random_blocks(np.random.default_rng(SEED), actions):
        gen.evaluate_action(block)
    return gen


def members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as zf:
        return {i.filename: zf.read(i) for i in zf.infolist()}


def write(path: Path, parts: dict[str, bytes], method: int = zipfile.ZIP_STORED) -> Path:
    with zipfile.ZipFile(path, "w", method) as zf:
        for name, data in parts.items():
            zf.writestr(name, data)
    return path


def npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def array_of(parts: dict[str, bytes], name: str) -> np.ndarray:
    return np.load(io.BytesIO(parts[name]), allow_pickle=False)


def meta_of(parts: dict[str, bytes]) -> dict[str, Any]:
    return json.loads(str(array_of(parts, "meta.npy")))


def with_meta(parts: dict[str, bytes], meta: dict[str, Any]) -> dict[str, bytes]:
    return {**parts, "meta.npy": npy(np.array(json.dumps(meta)))}


def runs_safely(gen: RewardGenerator) -> None:
    """A loaded generator's next actions: finite rewards in range, a finite state."""
    rng = np.random.default_rng(SEED + 1)
    for block in [*random_blocks(rng, 2), np.array([[1e9, -1e9, 5.0]])]:
        result = gen.evaluate_action(block)
        assert math.isfinite(result.reward)
        assert -2.0 <= result.reward <= 1.0
        assert ((result.evaluations >= 0) & (result.evaluations <= 1)).all()
    gen.begin_action()
    gen.observe([2.0, 20.0, 0.0])
    assert math.isfinite(gen.end_action().reward)
    for key, value in gen.state._asdict().items():
        assert np.isfinite(value).all(), key
    gen.learned_state()


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("saved") / "sgr.npz"
    gen = warm()
    gen.freeze()  # a learned flag: kept
    gen.save(path)
    return path


def test_round_trip_keeps_learning_and_frozen_and_drops_the_work_space(saved, tmp_path):
    gen = warm()
    gen.freeze()
    twin = RewardGenerator.load(saved)
    assert twin.frozen
    for key, value in gen.state._asdict().items():
        if key != "scratch":
            np.testing.assert_array_equal(value, getattr(twin.state, key), err_msg=key)
            assert getattr(twin.state, key).flags.writeable
    names = set(members(saved))
    assert {"state_scratch.npy", "state_par.npy", "state_ipar.npy"}.isdisjoint(names)
    gen.evaluate_action(np.zeros((200_000, 3)))  # scratch grows to millions of entries
    gen.save(tmp_path / "big.npz")
    assert (tmp_path / "big.npz").stat().st_size < 200_000  # was 64 MB (the work space)
    ref = warm()
    ref.freeze()
    for block in random_blocks(np.random.default_rng(3), 3):
        a, b = ref.evaluate_action(block), twin.evaluate_action(block)
        assert a.reward == b.reward
        np.testing.assert_array_equal(a.evaluations, b.evaluations)


def test_round_trip_of_other_predictors_and_options(tmp_path):
    sensors = [
        SensorSpec("a", 0, 10, predictor=PredictorSpec("linear", window=3, history=20)),
        SensorSpec("b", 0, 100, out_of_range="keep", predictor=PredictorSpec("last", 1, 5)),
        SensorSpec("c", 0, 1, predictor=PredictorSpec("svr", 4, 30, gamma=0.5, units="raw")),
    ]
    gen = RewardGenerator(sensors, sgreward.WeightedAverageIntegration(), 0.1)
    for block in random_blocks(np.random.default_rng(1), 5, 40):
        gen.evaluate_action(block)
    gen.save(tmp_path / "g.npz")
    twin = RewardGenerator.load(tmp_path / "g.npz")
    for key, value in gen.state._asdict().items():
        if key != "scratch":
            np.testing.assert_array_equal(value, getattr(twin.state, key), err_msg=key)
    runs_safely(twin)


def refused(path: Path, member: str | None, match: str = "") -> SavedStateError:
    with pytest.raises(SavedStateError, match=match) as info:
        RewardGenerator.load(path)
    assert info.value.file == str(path)
    assert info.value.member == member, str(info.value)
    assert str(path) in str(info.value)
    assert isinstance(info.value, ConfigError)
    return info.value


def changed(saved: Path, tmp: Path, field: str, edit: Any) -> Path:
    parts = members(saved)
    name = f"state_{field}.npy"
    array = array_of(parts, name).copy()
    slot = int(array_of(parts, "state_slot.npy")[0])  # sensor 0's fit
    assert slot >= 0
    assert array_of(parts, "state_cache_terms.npy")[0, slot] > 0
    out = edit(array, slot)
    return write(tmp / "bad.npz", {**parts, name: npy(array if out is None else out)})


@pytest.mark.parametrize(
    ("field", "edit", "match"),
    [
        ("hist_len", lambda a, s: a.__setitem__(0, 10**6), r"hist_len\[0\].*outside \[0, 100\]"),
        ("hist_len", lambda a, s: a.__setitem__(1, -1), "outside"),
        ("hist_len", lambda a, s: a.__setitem__(2, 50), "same inputs"),
        ("slot", lambda a, s: a.__setitem__(0, 8), r"outside \[-1, 8\)"),
        ("slot", lambda a, s: a.__setitem__(0, -5), "outside"),
        ("cache_next", lambda a, s: a.__setitem__(1, -1), "outside"),
        ("cache_len", lambda a, s: a.__setitem__((0, 0), 10**9), "holds"),
        ("cache_terms", lambda a, s: a.__setitem__((0, 0), 10**9), "terms"),
        ("cache_index", lambda a, s: a.__setitem__((0, s, 0), -(2**40)), "indices"),
        ("cache_index", lambda a, s: a.__setitem__((0, s, 0), 10**6), "indices"),
        ("cache_coef", lambda a, s: a.__setitem__((0, s, 0), 1e300), "dual coefficient"),
        ("cache_b", lambda a, s: a.__setitem__((0, s, 1), -1.0), "gamma"),
        ("delta", lambda a, s: a.__setitem__(0, np.nan), "finite"),
        ("delta", lambda a, s: a.__setitem__(1, np.inf), "finite"),
        ("delta", lambda a, s: a.__setitem__(1, 1e6), "out of range"),
        ("hist", lambda a, s: a.__setitem__((0, 0), -1e6), "outside"),
        ("cache_scaled", lambda a, s: a.__setitem__((0, s, 3), 0.123), "scaled"),
        ("m_e", lambda a, s: a.__setitem__(0, 1.5), "outside"),
        ("d", lambda a, s: a.__setitem__(0, -1.0), "below 0"),
        ("inputs", lambda a, s: a.__setitem__(0, 7), "one count"),
        ("total", lambda a, s: a.__setitem__(0, 1e15), "sum"),
        ("glob", lambda a, s: a.__setitem__(0, 0.005), "disagrees"),  # gamma_e: not the config's
        ("glob", lambda a, s: a.__setitem__(1, 0.5), "disagrees"),
        ("hist_len", lambda a, s: a.astype(np.int32), "expected"),  # a recompile once; now refused
        ("hist", lambda a, s: a.astype(np.float32), "expected"),
        ("active", lambda a, s: a.astype(np.uint8), "expected"),
        ("hist", lambda a, s: a[:, :-1], "expected"),
        ("slot", lambda a, s: np.concatenate([a, a]), "expected"),
    ],
)
def test_each_bad_value_is_refused_naming_the_member(saved, tmp_path, field, edit, match):
    refused(changed(saved, tmp_path, field, edit), f"state_{field}.npy", match)


def test_byte_swapped_and_fortran_ordered_arrays_load_native(saved, tmp_path):
    parts = members(saved)
    for name in list(parts):
        if name.startswith("state_"):
            a = array_of(parts, name)
            a = a.astype(a.dtype.newbyteorder(">")) if a.dtype.itemsize > 1 else a
            parts[name] = npy(np.asfortranarray(a))
    twin = RewardGenerator.load(write(tmp_path / "swapped.npz", parts))
    for key, value in RewardGenerator.load(saved).state._asdict().items():
        got = getattr(twin.state, key)
        np.testing.assert_array_equal(value, got, err_msg=key)
        assert got.dtype.isnative, key
        assert got.flags.c_contiguous, key
    runs_safely(twin)


def test_bool_bytes_other_than_0_and_1_are_refused(saved, tmp_path):
    parts = members(saved)
    raw = bytearray(parts["state_active.npy"])
    raw[-1] = 7
    refused(
        write(tmp_path / "b.npz", {**parts, "state_active.npy": bytes(raw)}),
        "state_active.npy",
        "0 or 1",
    )


def test_metadata_is_the_single_source_of_the_constants(saved, tmp_path):
    parts = members(saved)
    meta = meta_of(parts)
    other = json.loads(json.dumps(meta))
    other["gamma_e"] = 0.005
    refused(write(tmp_path / "g.npz", with_meta(parts, other)), "state_glob.npy", "disagrees")
    other = json.loads(json.dumps(meta))
    other["sensors"][0]["predictor"]["history"] = 50
    refused(write(tmp_path / "h.npz", with_meta(parts, other)), "state_hist_len.npy", "outside")
    other = json.loads(json.dumps(meta))
    other["sensors"][0]["max"] = 6.0  # the inputs were clipped to another range
    refused(write(tmp_path / "m.npz", with_meta(parts, other)), "state_hist.npy", "outside")
    for bad, match in [
        ({**meta, "gamma_e": True}, "gamma_e"),
        ({**meta, "format": 4}, "format 4"),
        ({**meta, "extra": 1}, "unknown keys"),
        ({**meta, "sensors": "abc"}, "list"),
        ({**meta, "integration": {"name": "pickle"}}, "integration"),
        ({**meta, "options": {"delta_update": 1}}, "options"),
        ({**meta, "gamma_e": 10**400}, "finite"),
    ]:
        refused(write(tmp_path / "x.npz", with_meta(parts, bad)), "meta.npy", match)
    deep = {**parts, "meta.npy": npy(np.array("[" * 100_000 + "]" * 100_000))}
    refused(write(tmp_path / "deep.npz", deep), "meta.npy", "RecursionError|JSON|object")


def test_format_1_files_are_read_only_if_their_constants_agree(saved, tmp_path):
    gen = RewardGenerator.load(saved)
    parts = members(saved)
    meta = meta_of(parts)
    meta["format"] = 1
    old = with_meta(parts, meta)
    old["state_par.npy"] = npy(gen.state.par)
    old["state_ipar.npy"] = npy(np.ascontiguousarray(gen.state.ipar[:, :3]))  # before fit_on
    old["state_scratch.npy"] = b"never read"
    for added in ("lin", "lin_age"):  # format 3's running sums, rebuilt from the history
        del old[f"state_{added}.npy"]
    twin = RewardGenerator.load(write(tmp_path / "v1.npz", old))
    np.testing.assert_array_equal(twin.state.delta, gen.state.delta)
    par = gen.state.par.copy()
    par[0, 2] = 1e6  # a max the config does not have
    old["state_par.npy"] = npy(par)
    refused(write(tmp_path / "v1bad.npz", old), "state_par.npy", "disagree")


def test_members_missing_unexpected_or_inflated(saved, tmp_path):
    parts = members(saved)
    refused(write(tmp_path / "a.npz", {k: v for k, v in parts.items() if k != "state_slot.npy"}),
            "state_slot.npy", "missing")  # fmt: skip
    refused(write(tmp_path / "b.npz", {**parts, "state_scratch.npy": npy(np.zeros(3))}),
            "state_scratch.npy", "unexpected")  # fmt: skip
    # a zip bomb: 200 MB of zeros deflated into ~200 KB, refused from the directory unread
    bomb = {**parts, "state_hist.npy": npy(np.zeros(25_000_000))}
    path = write(tmp_path / "bomb.npz", bomb, zipfile.ZIP_DEFLATED)
    assert path.stat().st_size < 1_000_000
    refused(path, "state_hist.npy", "refused unread")
    many = {**parts, **{f"x{i}": b"" for i in range(300)}}
    refused(write(tmp_path / "many.npz", many), None, "too many")
    header = npy(array_of(parts, "state_d.npy")).replace(b"(3,)", b"(10000000000,)")
    refused(write(tmp_path / "h.npz", {**parts, "state_d.npy": header}), "state_d.npy", "expected")


def test_not_regular_files_truncation_and_junk(saved, tmp_path):
    refused(tmp_path, None, "regular file")
    refused(tmp_path / "missing.npz", None, "No such file")
    fifo = tmp_path / "fifo.npz"
    os.mkfifo(fifo)
    previous = signal.signal(signal.SIGALRM, lambda *_: pytest.fail("load() hung on a FIFO"))
    signal.alarm(10)
    try:
        refused(fifo, None, "regular file")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    data = saved.read_bytes()
    for cut in (0, 1, 30, len(data) // 2, len(data) - 23, len(data) - 1):
        (tmp_path / "cut.npz").write_bytes(data[:cut])
        with pytest.raises(SavedStateError):
            RewardGenerator.load(tmp_path / "cut.npz")
    (tmp_path / "junk.npz").write_bytes(b"not numpy")
    refused(tmp_path / "junk.npz", None, "not a saved generator")


def mutate(data: bytes, rng: np.random.Generator) -> bytes:
    """One random damage to a saved file: values, shapes, dtypes, headers, bytes, bombs."""
    parts = {}
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        parts = {i.filename: zf.read(i) for i in zf.infolist()}
    name = str(rng.choice(sorted(parts)))
    kind = int(rng.integers(10))
    if kind == 0:  # flip bits anywhere in the file (the CRCs catch most)
        raw = bytearray(data)
        for _ in range(int(rng.integers(1, 9))):
            raw[int(rng.integers(len(raw)))] ^= 1 << int(rng.integers(8))
        return bytes(raw)
    if kind == 1:
        return data[: int(rng.integers(len(data)))]
    if kind == 2 and name != "meta.npy":  # nasty values, valid file
        a = array_of(parts, name).copy()
        if a.size:
            flat = a.reshape(-1)
            for _ in range(int(rng.integers(1, 4))):
                i = int(rng.integers(flat.size))
                if a.dtype.kind == "f":
                    flat[i] = rng.choice([np.nan, np.inf, -np.inf, 1e308, -1e308, 0.0, -1.0, 1e-300,
                                          flat[i] * (1 + 1e-15), rng.normal() * 100])  # fmt: skip
                elif a.dtype.kind == "i":
                    flat[i] = rng.choice([-1, -2, 8, 9, 100, 101, 2000, 10**6, -(2**62), 2**62,
                                          int(flat[i]) + 1, int(flat[i]) - 1])  # fmt: skip
                else:
                    flat[i] = not flat[i]
        parts[name] = npy(a)
    elif kind == 3 and name != "meta.npy":  # another dtype, shape or byte order
        a = array_of(parts, name)
        choice = int(rng.integers(5))
        a = (a.astype(rng.choice(["<i4", ">i8", "<f4", ">f8", "|b1", "<u8", "<c16"]))
             if choice == 0 else a.reshape(-1) if choice == 1 else a[..., :-1] if choice == 2
             else np.concatenate([a, a]) if choice == 3 and a.ndim else a.byteswap())  # fmt: skip
        parts[name] = npy(a)
    elif kind == 4:  # a header that lies about the shape or the dtype
        raw = parts[name]
        for old, new in [(b"(", b"(1000000000, "), (b"<f8", b">f8"), (b"<i8", b"<f8"),
                         (b"False", b"True"), (b"'descr'", b"'descx'")]:  # fmt: skip
            if rng.random() < 0.4:
                raw = raw.replace(old, new, 1)
        parts[name] = raw
    elif kind == 5:  # a bomb in place of a member
        parts[name] = npy(np.zeros(int(rng.choice([10**5, 10**6]))))
        return _zip(parts, zipfile.ZIP_DEFLATED)
    elif kind == 6:  # metadata from another config
        meta = meta_of(parts)
        sensor = meta["sensors"][int(rng.integers(len(meta["sensors"])))]
        field = str(rng.choice(["min", "max", "delta0", "n", "beta", "out_of_range"]))
        factor = float(rng.choice([0.5, 2.0]))
        sensor[field] = "keep" if field == "out_of_range" else sensor[field] * factor
        if rng.random() < 0.5:
            sensor["predictor"]["window"] = int(rng.integers(1, 8))
        if rng.random() < 0.3:
            meta["gamma_e"] = float(rng.choice([0.005, 0.5, 1.0]))
        parts = with_meta(parts, meta)
    elif kind == 7:
        parts.pop(name)
    elif kind == 8:
        parts[str(rng.choice(["state_scratch.npy", "state_par.npy", name + "x"]))] = parts[name]
    else:  # raw bytes of one member changed (valid CRC: the schema must catch it)
        raw = bytearray(parts[name])
        for _ in range(int(rng.integers(1, 5))):
            raw[int(rng.integers(len(raw)))] = int(rng.integers(256))
        parts[name] = bytes(raw)
    return _zip(parts, zipfile.ZIP_STORED)


def _zip(parts: dict[str, bytes], method: int) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", method) as zf:
        for name, data in parts.items():
            zf.writestr(name, data)
    return buffer.getvalue()


def try_one(path: Path) -> str:
    """``"refused"``, ``"ran"``, or an AssertionError/other exception (a failure)."""
    try:
        gen = RewardGenerator.load(path)
    except SavedStateError as exc:
        message = str(exc)
    else:
        runs_safely(gen)
        return "ran"
    assert message.startswith(f"{path}: "), message
    assert "\n" not in message, message
    return "refused"


def test_mutation_campaign(saved, tmp_path):
    rng = np.random.default_rng(SEED)
    data = saved.read_bytes()
    counts = {"refused": 0, "ran": 0}
    for k in range(250):
        path = tmp_path / f"m{k}.npz"
        path.write_bytes(mutate(data, rng))
        counts[try_one(path)] += 1
        path.unlink()
    assert counts["refused"] > 150, counts
    assert counts["ran"] > 10, counts


def _campaign(n: int) -> None:  # pragma: no cover - run by hand
    """Mutate ``n`` files, each loaded and run in its own subprocess; print the outcomes."""
    import subprocess
    import tempfile
    from collections import Counter

    work = Path(tempfile.mkdtemp())
    gen = warm()
    gen.save(work / "base.npz")
    data, rng, outcomes = (
        (work / "base.npz").read_bytes(),
        np.random.default_rng(SEED + 7),
        Counter(),
    )
    batch = 200
    for start in range(0, n, batch):
        paths = []
        for k in range(start, min(n, start + batch)):
            paths.append(work / f"m{k}.npz")
            paths[-1].write_bytes(mutate(data, rng))
        code = ("import sys; sys.path.insert(0, 'tests/core'); from test_savefile import try_one\n"
                "from pathlib import Path\nfor p in sys.argv[1:]:\n"
                "    try: print(try_one(Path(p)), flush=True)\n"
                "    except BaseException as e:\n"
                "        print('FAIL', p, type(e).__name__, str(e)[:200])\n")  # fmt: skip
        proc = subprocess.run(
            [sys.executable, "-c", code, *map(str, paths)], capture_output=True, text=True
        )
        lines = proc.stdout.splitlines()
        outcomes.update(line.split()[0] for line in lines)
        if proc.returncode != 0:
            outcomes[f"crash rc={proc.returncode}"] += 1
            print("CRASH after", len(lines), proc.stderr[-500:])
        for line in lines:
            if line.startswith("FAIL"):
                print(line)
        for p in paths:
            p.unlink()
    print(dict(outcomes))


if __name__ == "__main__":  # pragma: no cover
    _campaign(int(sys.argv[1]) if len(sys.argv) > 1 else 2000)
