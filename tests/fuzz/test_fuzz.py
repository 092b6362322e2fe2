"""A bounded fuzz suite over every input surface (fixed seed; counts in the session summary).

Each case either raises one of the project's errors, naming what was wrong, with the
object it was given unchanged, or returns a finite result in range (``M_E`` in [0, 1],
``M*`` <= 0 for the logarithmic integration, finite for the weighted average) with no
warning, and leaves a finite state. Any other exception, a warning, a change of state on
rejection or a non-finite number fails the case; the first failures are shown.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import sgreward
import sgreward.envs
from sgreward import (
    ActionStateError,
    ConfigError,
    LogarithmicIntegration,
    MapError,
    SensorInputError,
    SGRError,
    WeightedAverageIntegration,
    make_generator,
)
from sgreward.config import config_from_dict, dump_config
from sgreward.core import indicators
from sgreward.envs import PathGridEnv, parse_map
from sgreward.gym import SGRReward
from sgreward.replay import evaluate_log

SEED = 20261213
CONFIG = sgreward.paper_config()
COUNTS: dict[str, int] = {}  # the cases each family ran, for the summary line
#: Cases per family: each family runs all of its own (Outcome.check), whichever pytest-xdist
#: worker runs it, and together they are at least 10,000 (test_fuzz_suite_size).
CASES = {
    "sensor inputs (fast engine)": 5000,
    "sensor inputs (reference engine)": 400,
    "sensor inputs (fast vs reference validation)": 1500,
    "call orders (both engines)": 1200,
    "indicators and integrations": 2500,
    "configs (TOML documents and files)": 1500,
    "CSV logs": 900,
    "maps": 800,
    "wrapper sensor functions": 600,
}


REFUSED = "refused"


class Outcome:
    """Collects the failures of one family of cases, and how many inputs were refused."""

    def __init__(self, family: str):
        self.family = family
        self.cases = 0
        self.refused = 0
        self.failures: list[str] = []

    def case(self, description: str, run: Callable[[], object]) -> None:
        self.cases += 1
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                if run() == REFUSED:
                    self.refused += 1
            except AssertionError as exc:
                self.failures.append(f"{description}: {exc}")
            except SGRError as exc:  # a case that should have been accepted
                self.failures.append(f"{description}: unexpected {type(exc).__name__}: {exc}")
            except Exception as exc:
                self.failures.append(
                    f"{description}: non-project exception {type(exc).__name__}: {exc}"
                )
        if caught:
            self.failures.append(f"{description}: warning {caught[0].message}")

    def check(self, mixed: bool = True) -> None:
        """No failure, all of the family's :data:`CASES`; with ``mixed``, both accepted and
        refused inputs among the cases."""
        COUNTS[self.family] = self.cases
        expected = CASES.get(self.family, self.cases)
        assert self.cases == expected, f"{self.family}: {self.cases} cases of {expected}"
        assert not self.failures, f"{len(self.failures)} failures, first: {self.failures[:5]}"
        if mixed:  # a fuzzer that only ever hits one side tests little
            share = self.refused / self.cases
            assert 0.05 < share < 0.95, f"{self.family}: {share:.0%} of the cases refused"


def _finite_state(gen: Any) -> None:
    for s in gen.sensors:
        assert math.isfinite(s.delta), "delta not finite"
        assert math.isfinite(s.d), "d not finite"
        assert np.isfinite(np.asarray(s.history, dtype=float)).all(), "history not finite"


def _fingerprint(gen: Any) -> tuple[Any, ...]:
    """Everything a call may change, as plain values (both engines)."""
    parts: list[Any] = [getattr(gen, "_in_action", None)]
    clipped = getattr(gen, "_clipped", None)
    parts.append(None if clipped is None else np.asarray(clipped).tobytes())
    state = getattr(gen, "state", None)
    if state is not None:  # the fast engine: every array of its state
        return (*parts, *(np.asarray(v).tobytes() for v in state))
    for s in gen.sensors:  # the reference engine's per-sensor objects
        history = np.asarray(s.history, dtype=float).tobytes()
        per_action = tuple(getattr(s, k) for k in ("total", "count", "m_e", "active"))
        parts.append((s.delta, s.d, history, id(s.model), per_action))
    return tuple(parts)


def _check_result(res: Any, integration: str) -> None:
    ev = np.asarray(res.evaluations)
    assert np.isfinite(ev).all(), f"M_E {ev}"
    assert ((ev >= 0) & (ev <= 1)).all(), f"M_E {ev}"
    assert math.isfinite(res.reward), f"M* {res.reward}"
    if integration == "logarithmic":
        assert res.reward <= 0.0, f"M* {res.reward} > 0"


# ---------------------------------------------------------------------- sensor inputs
_EXTREMES = [
    0.0, -0.0, 1e-310, -1e-310, 1.0, 5.0, 100.0, -1.0, 1e6, -1e6, 1e12, 1e154, 1e300,
    1.7e308, -1.7e308, 2.0 ** 53, math.nan, math.inf, -math.inf,
]  # fmt: skip


def _values(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    kind = rng.integers(5)
    if kind == 0:  # the paper's kind of data
        base = rng.choice([2.0, 8.0, 20.0, 70.0, 0.0, 1.0], size=shape)
        return base + 0.5 * rng.uniform(-1, 1, size=shape)
    if kind == 1:  # extremes mixed in
        out = rng.uniform(-10, 110, size=shape)
        mask = rng.random(shape) < 0.2
        out[mask] = rng.choice(_EXTREMES, size=int(mask.sum()))
        return out
    if kind == 2:  # log-uniform magnitudes of both signs
        return np.sign(rng.uniform(-1, 1, size=shape)) * 10.0 ** rng.uniform(-320, 308, shape)
    if kind == 3:  # long runs of zeros (Eq. 8) and constants
        return np.where(rng.random(shape) < 0.7, 0.0, rng.choice([1.0, 70.0], size=shape))
    return rng.normal(0, 1e3, size=shape)


def _readings(rng: np.random.Generator, n_sensors: int, single: bool) -> Any:
    """A block, a reading or a mapping; mostly well-formed, sometimes not."""
    with np.errstate(all="ignore"), warnings.catch_warnings():  # the casts below are ours
        warnings.simplefilter("ignore")
        return _make_readings(rng, n_sensors, single)


def _make_readings(rng: np.random.Generator, n_sensors: int, single: bool) -> Any:
    rows = int(rng.choice([0, 1, 2, 7, 30, 100]))
    shape: tuple[int, ...] = (n_sensors,) if single else (rows, n_sensors)
    form = rng.integers(14)
    names = CONFIG.sensor_names
    if form == 0:
        shape = (n_sensors + 1,) if single else (rows, n_sensors - 1)
    elif form == 1:
        shape = (1, n_sensors) if single else (rows,)
    elif form == 2:
        shape = (2, 2, n_sensors)
    values = _values(rng, shape)
    if form == 3:
        return values.astype(rng.choice([np.float32, np.float16, np.int64, np.uint8, np.int8]))
    if form == 4:
        return values.astype(rng.choice([np.bool_, np.complex128, object, str]))
    if form == 5:
        return values.astype("datetime64[s]") if np.isfinite(values).all() else values
    if form == 6:
        return np.ma.array(values, mask=rng.random(values.shape) < 0.3)
    if form == 7:
        return values.tolist()
    if form == 8:
        flat = values.tolist()
        return [True, *flat[1:]] if single and flat else flat
    if form == 9 and values.ndim == (1 if single else 2):
        columns = values.T if not single else values
        data: dict[Any, Any] = {n: columns[i] for i, n in enumerate(names[: len(columns)])}
        change = rng.integers(4)
        if change == 1 and data:
            data.pop(names[0], None)
        elif change == 2:
            data["sonar"] = columns[0] if len(columns) else 1.0
        elif change == 3 and not single and len(columns) and len(columns[0]) > 1:
            data[names[0]] = columns[0][:-1]
        return data
    if form == 10:
        return rng.choice(["1.0", b"2", "abc", None, 10**400])
    if form == 11:
        return [[10**400, 20, 0]] if not single else [10**400, 20, 0]
    return values


def _engine_case(gen: Any, integration: str, rng: np.random.Generator, single: bool) -> object:
    readings = _readings(rng, len(gen.sensor_names), single)
    if single:  # streaming: a bad reading changes nothing; the action goes on
        gen.begin_action()
        before = _fingerprint(gen)
        try:
            gen.observe(readings)
        except SensorInputError as exc:
            assert _fingerprint(gen) == before, f"state changed on a refused reading: {exc}"
            gen.observe([2.0, 20.0, 0.0])
            _check_result(gen.end_action(), integration)
            return REFUSED
        res = gen.end_action()
    else:
        before = _fingerprint(gen)
        try:
            res = gen.evaluate_action(readings)
        except SensorInputError as exc:
            assert _fingerprint(gen) == before, f"state changed on a refused block: {exc}"
            assert str(exc), "empty message"
            return REFUSED
    _check_result(res, integration)
    _finite_state(gen)


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_fuzz_sensor_inputs(engine):
    rng = np.random.default_rng([SEED, 1, engine == "fast"])
    out = Outcome(f"sensor inputs ({engine} engine)")
    n_cases = CASES[out.family]
    gens = {i: make_generator(CONFIG, i, engine) for i in ("logarithmic", "weighted_average")}
    for k in range(n_cases):
        integration = "logarithmic" if k % 2 else "weighted_average"
        gen = gens[integration]
        if engine == "reference" and len(gen.sensors[0].history) > 40:
            gens[integration] = gen = make_generator(CONFIG, integration, engine)
        single = bool(rng.random() < 0.25)
        out.case(
            f"{engine} #{k}", lambda g=gen, i=integration, s=single: _engine_case(g, i, rng, s)
        )
    out.check()


def test_fuzz_both_engines_accept_and_refuse_the_same_inputs():
    rng = np.random.default_rng([SEED, 2])
    fast = make_generator(CONFIG, engine="fast")
    ref = make_generator(CONFIG, engine="reference")
    out = Outcome("sensor inputs (fast vs reference validation)")
    for k in range(CASES[out.family]):
        readings = _readings(rng, 3, single=False)

        def run(readings: Any = readings) -> object:
            results = []
            for gen in (fast, ref):
                try:
                    results.append(("ok", gen.check_block(readings).tobytes()))
                except SensorInputError as exc:
                    results.append(("error", str(exc)))
            assert results[0] == results[1], f"{results[0]!r:.200} != {results[1]!r:.200}"
            return REFUSED if results[0][0] == "error" else None

        out.case(f"validation #{k}", run)
    out.check()


_CALLS = ("begin", "observe", "observe", "observe", "end", "evaluate", "reset", "copy", "bad")


def test_fuzz_call_orders():
    """Random sequences of the streaming and batch calls on both engines."""
    rng = np.random.default_rng([SEED, 3])
    out = Outcome("call orders (both engines)")
    good = np.array([[2.0, 20.0, 0.0], [2.2, 20.0, 0.0], [7.9, 70.0, 1.0]])
    for k in range(CASES[out.family]):
        engine = "reference" if k % 6 == 0 else "fast"
        gen = make_generator(CONFIG, engine=engine)
        calls = rng.choice(_CALLS, size=int(rng.integers(1, 12)))

        def run(gen: Any = gen, calls: Any = calls) -> None:
            for call in calls:
                before = _fingerprint(gen)
                try:
                    if call == "begin":
                        gen.begin_action()
                    elif call == "observe":
                        gen.observe(good[int(rng.integers(3))])
                    elif call == "end":
                        _check_result(gen.end_action(), "logarithmic")
                    elif call == "evaluate":
                        _check_result(gen.evaluate_action(good), "logarithmic")
                    elif call == "reset":
                        gen.reset()
                    elif call == "copy":
                        gen = gen.copy()
                    else:
                        gen.observe([np.nan, 1.0, 0.0])
                except (ActionStateError, SensorInputError) as exc:
                    assert _fingerprint(gen) == before, f"{call}: state changed ({exc})"
            _finite_state(gen)

        out.case(f"calls #{k} {list(calls)}", run)
    out.check(mixed=False)


# ---------------------------------------------------------------------- numeric functions
def test_fuzz_indicators_and_integrations():
    rng = np.random.default_rng([SEED, 4])
    out = Outcome("indicators and integrations")
    pool = np.array([*_EXTREMES, 0.08, 0.5, 20.0, 250.0, 2e6, -5.0])
    for k in range(CASES[out.family]):
        a, b, c, d = (rng.choice(pool, size=int(rng.integers(1, 6))) for _ in range(4))

        def run(a: Any = a, b: Any = b, c: Any = c, d: Any = d, k: int = k) -> object:
            fn = k % 5
            try:
                if fn == 0:
                    v = indicators.magnitude(a[:, None], b[:1], c[:1], d[:1])
                elif fn == 1:
                    v = indicators.predictability(a, b[:1])
                elif fn == 2:
                    v = indicators.no_input(np.abs(a), b[:1])
                elif fn == 3:
                    v = indicators.combine(np.clip(a, 0, 1), np.clip(b[:1], 0, 1), 0.7)
                else:
                    v = _integration_case(a, b, rng)
            except (SensorInputError, ConfigError):
                return REFUSED
            arr = np.asarray(v, dtype=float)
            assert np.isfinite(arr).all(), f"not finite: {arr}"
            if fn < 4:
                assert ((arr >= 0) & (arr <= 1)).all(), f"outside [0, 1]: {arr}"

        out.case(f"numeric #{k}", run)
    out.check()


def _integration_case(a: np.ndarray, b: np.ndarray, rng: np.random.Generator) -> Any:
    with np.errstate(all="ignore"):  # the test's own arithmetic on infinities
        ev = np.nan_to_num(np.clip(np.abs(a) / (1 + np.abs(a)), 0, 1), nan=1.0)
    mask = rng.random(ev.shape) < 0.7
    if rng.random() < 0.5:
        value = LogarithmicIntegration(rho=float(rng.choice([1e-9, 0.1, 1.0, 1e6, 1e308])))(
            ev, mask
        )
        assert (np.asarray(value) <= 0).all(), f"M*_prop > 0: {value}"
        return value
    x = [float(rng.choice([-1e3, -100, -2, 0, 0.5, 1.1, 2.4, 100, 1e3, 1e-300])) for _ in "1234"]
    return WeightedAverageIntegration(*x)(ev, mask)


# ---------------------------------------------------------------------- configs
_FIELD_VALUES: list[Any] = [
    0, 1, -1, 0.5, 1e-300, 1e308, -1e308, math.nan, math.inf, 10**30, True, "x", "svr",
    "linear", "last", "scale", [1], {"a": 1}, 2.0, 100, 5000, 1e6, 1e-6, "clip", "error", "keep",
]  # fmt: skip


def _mutated_config(rng: np.random.Generator) -> dict[str, Any]:
    import tomllib

    data: dict[str, Any] = tomllib.loads(dump_config(CONFIG))
    for _ in range(int(rng.integers(1, 4))):
        # (an earlier mutation may have replaced the table this one would edit)
        with contextlib.suppress(TypeError, KeyError, AttributeError, IndexError, ValueError):
            _mutate(data, rng)
    return data


def _mutate(data: dict[str, Any], rng: np.random.Generator) -> None:
    where = rng.integers(5)
    value = _FIELD_VALUES[int(rng.integers(len(_FIELD_VALUES)))]
    if where == 0:
        sensor = data["sensor"][int(rng.integers(len(data["sensor"])))]
        sensor[str(rng.choice([*sensor.keys(), "bogus"]))] = value
    elif where == 1:
        predictor = data["sensor"][int(rng.integers(len(data["sensor"])))]["predictor"]
        predictor[str(rng.choice([*predictor.keys(), "bogus"]))] = value
    elif where == 2:
        table = data["integration"][str(rng.choice(["logarithmic", "weighted_average"]))]
        table[str(rng.choice([*table.keys()]))] = value
    elif where == 3:
        data[str(rng.choice(["gamma_e", "integration", "sensor", "predictor", "bogus"]))] = value
    else:
        data["integration"]["method"] = value


def _config_case(rng: np.random.Generator, tmp: Path, k: int) -> object:
    if k % 5 == 4:  # whole files: encodings, BOM, junk, nesting
        text = dump_config(CONFIG).encode()
        kind = k % 4
        if kind == 0:
            raw = b"\xef\xbb\xbf" + text
        elif kind == 1:
            at = int(rng.integers(len(text)))
            raw = text[:at] + bytes([int(rng.integers(128, 256))]) + text[at:]
        elif kind == 2:
            raw = rng.bytes(int(rng.integers(1, 200)))
        else:
            raw = b"x = " + b"[" * int(rng.integers(100, 3000))
        path = tmp / f"c{k}.toml"
        path.write_bytes(raw)
        try:
            config = sgreward.load_config(path)
        except ConfigError as exc:
            assert str(path) in str(exc), f"message does not name the file: {exc}"
            return REFUSED
        _use_config(config, rng)
        return
    try:
        config = config_from_dict(_mutated_config(rng))
    except ConfigError as exc:
        assert str(exc), "empty message"
        return REFUSED
    _use_config(config, rng)


def _use_config(config: sgreward.SGRConfig, rng: np.random.Generator) -> None:
    strict = {s.name for s in config.sensors if s.out_of_range == "error"}
    for integration in ("logarithmic", "weighted_average"):
        gen = sgreward.RewardGenerator.from_config(config, integration)
        for _ in range(3):
            block = rng.uniform(-5, 110, size=(20, len(config.sensors)))
            try:
                result = gen.evaluate_action(block)
            except SensorInputError as exc:  # out of range for a sensor that refuses that
                assert exc.sensor in strict, str(exc)
                assert "outside its range" in str(exc), str(exc)
                continue
            _check_result(result, integration)
        _finite_state(gen)


def test_fuzz_configs(tmp_path):
    rng = np.random.default_rng([SEED, 5])
    out = Outcome("configs (TOML documents and files)")
    for k in range(CASES[out.family]):
        out.case(f"config #{k}", lambda k=k: _config_case(rng, tmp_path, k))
    out.check()


# ---------------------------------------------------------------------- CSV logs
def _csv_case(rng: np.random.Generator, tmp: Path, k: int) -> object:
    names = list(CONFIG.sensor_names)
    header = [*names, "t"]
    if rng.random() < 0.3:
        rng.shuffle(header)
    lines = [",".join(header).encode()]
    bad_lines: set[int] = set()
    blank = 0
    n_rows = int(rng.integers(0, 40))
    for r in range(n_rows):
        cells = [f"{v:.6g}" for v in rng.uniform(0, 10, len(header))]
        defect = rng.integers(12)
        line_no = r + 2
        if defect == 0:  # a sensor column's cell (other columns are not read)
            cells[header.index(str(rng.choice(names)))] = str(
                rng.choice(["", "abc", "nan", "inf", "-inf", "1_0", "١٢", "1e999", "0x1"])
            )
        elif defect == 1:
            cells = cells[: int(rng.integers(len(cells)))]
        elif defect == 2:
            cells.append("9")
        row = ",".join(cells).encode()
        if defect == 3:
            at = int(rng.integers(len(row) + 1))
            row = row[:at] + bytes([int(rng.choice([0x80, 0xC3, 0xFF, 0xFE]))]) + row[at:]
        if not row:
            blank += 1  # a row cut to nothing is a blank line, which a log may have
        elif defect <= 3:
            bad_lines.add(line_no)
        lines.append(row)
    eol = b"\r\n" if rng.random() < 0.3 else b"\n"
    raw = eol.join(lines) + (eol if rng.random() < 0.8 else b"")
    if rng.random() < 0.2:
        raw = b"\xef\xbb\xbf" + raw
    path = tmp / f"log{k}.csv"
    path.write_bytes(raw)
    skip = bool(rng.random() < 0.5)
    gen = sgreward.RewardGenerator.from_config(CONFIG)
    replay = evaluate_log(path, gen, inputs_per_action=int(rng.integers(1, 12)), skip_bad=skip)
    try:
        records = list(replay)
    except SensorInputError as exc:
        assert bad_lines, f"unexpected error: {exc}"
        assert not skip, f"unexpected error with skip_bad: {exc}"
        first = min(bad_lines)
        assert f"{path}:{first}:" in str(exc), f"expected line {first}: {exc}"
        return REFUSED
    assert not (bad_lines and not skip), f"bad lines {sorted(bad_lines)} were accepted"
    assert replay.skipped == len(bad_lines), f"skipped {replay.skipped}, bad {len(bad_lines)}"
    assert sum(r.n_inputs for r in records) == n_rows - len(bad_lines) - blank
    for rec in records:
        _check_result(rec.result, "logarithmic")


def test_fuzz_csv_logs(tmp_path):
    rng = np.random.default_rng([SEED, 6])
    out = Outcome("CSV logs")
    for k in range(CASES[out.family]):
        out.case(f"csv #{k}", lambda k=k: _csv_case(rng, tmp_path, k))
    out.check()


# ---------------------------------------------------------------------- maps
def _map_case(rng: np.random.Generator, k: int) -> object:
    rows, cols = int(rng.integers(1, 8)), int(rng.integers(2, 10))
    cells = rng.choice(list("#.XYZW"), size=(rows, cols), p=[0.2, 0.6, 0.05, 0.05, 0.05, 0.05])
    if rng.random() < 0.8:  # one start and one goal, as a map needs
        flat = rng.permutation(rows * cols)[:2]
        cells.flat[flat[0]], cells.flat[flat[1]] = "S", "G"
    else:  # junk: several or no ends, unknown characters
        junk = rng.random(cells.shape) < 0.1
        cells[junk] = rng.choice(list("SG?x1"), size=int(junk.sum()))
    text = "\n".join(" ".join(r) for r in cells)
    if rng.random() < 0.2:
        text = "\ufeff; comment\n" + text
    if rng.random() < 0.2:
        lines = text.split("\n")
        lines[int(rng.integers(len(lines)))] += " ."
        text = "\n".join(lines)
    try:
        grid = parse_map(text, source=f"m{k}.txt")
    except MapError as exc:
        assert f"m{k}.txt:" in str(exc), f"message does not name the file: {exc}"
        return REFUSED
    env = PathGridEnv(grid, inputs_per_action=4, max_steps=20)
    env.reset(seed=k)
    gen = sgreward.RewardGenerator.from_config(CONFIG)
    for _ in range(20):
        _, _, term, trunc, info = env.step(int(rng.integers(4)))
        _check_result(gen.evaluate_action(info["sensors"]), "logarithmic")
        if term or trunc:
            break


def test_fuzz_maps():
    rng = np.random.default_rng([SEED, 7])
    out = Outcome("maps")
    for k in range(CASES[out.family]):
        out.case(f"map #{k}", lambda k=k: _map_case(rng, k))
    out.check()


# ---------------------------------------------------------------------- wrappers
def test_fuzz_wrapper_inputs():
    rng = np.random.default_rng([SEED, 8])
    out = Outcome("wrapper sensor functions")
    junk: list[Any] = [None, "x", np.zeros((0, 3)), np.full((5, 3), np.nan), [[1, 2]], 7]

    for k in range(CASES[out.family]):
        choice = int(rng.integers(len(junk) + 2))

        def sensors(obs: Any, info: dict[str, Any], choice: int = choice) -> Any:
            if choice == len(junk):
                raise RuntimeError("sensor bus timeout")
            if choice == len(junk) + 1:
                return info["sensors"]
            return junk[choice]

        def run(sensors: Any = sensors, choice: int = choice, k: int = k) -> object:
            env = SGRReward(
                gym.make("sgreward/PathGrid-v0"),
                sgreward.RewardGenerator.from_config(CONFIG),
                sensors=sensors,
            )
            env.reset(seed=k)
            try:
                _, reward, *_ = env.step(int(rng.integers(4)))
            except SensorInputError as exc:
                assert "step 1 of episode 1" in str(exc), f"does not name the step: {exc}"
                return REFUSED
            assert choice == len(junk) + 1, "junk was accepted"
            assert math.isfinite(float(reward))

        out.case(f"wrapper #{k}", run)
    out.check()


def test_fuzz_suite_size():
    """The families above together: >= 10,000 cases (each runs all of its own)."""
    assert sum(CASES.values()) >= 10_000, CASES
