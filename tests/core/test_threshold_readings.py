"""The readings of issue 21, each on a hand-checkable case: when Eq. 3 runs (per input or
per action), how long a threshold learns (run, episode, action), the detour maps, the
trial limit as a terminal, and the eight results of section 4.4 on hand-made summaries."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

import sgreward
from _support import load_example
from sgreward import ConfigError, PredictorSpec, RewardGenerator, SensorSpec
from sgreward.config import config_from_dict, dump_config
from sgreward.core.indicators import magnitude
from sgreward.engines._reference import ReferenceGenerator
from sgreward.envs import named_map, sensor_block
from sgreward.envs.maps import OPEN_DETOUR_SQUARES, parse_square
from sgreward.experiment import ExperimentSettings, run_one
from sgreward.experiment.fidelity import RESULTS, rank_key, results, seeds_needed
from sgreward.experiment.settings import Interpretation

CONFIG = sgreward.paper_config()
HOT = SensorSpec(
    "temperature", 0.0, 100.0, delta0=10.0, beta=0.001, predictor=PredictorSpec(kind="last")
)


def _gen(update: str, scope: str = "run") -> RewardGenerator:
    return RewardGenerator([HOT], delta_update=update, delta_scope=scope)


def _threshold_trace(gen: RewardGenerator, block: np.ndarray) -> np.ndarray:
    result = gen.evaluate_action(block, trace=True)
    assert result.trace is not None
    return result.trace.threshold[:, 0]


def test_per_input_threshold_moves_within_the_action():
    # Eq. 3 at every input with mu = 70: delta rises by beta * (70 - delta) per input, and
    # Eq. 1 at input n sees the threshold of input n - 1.
    gen = _gen("input")
    thr = _threshold_trace(gen, np.full((100, 1), 70.0))
    expected = 70.0 - 60.0 * 0.999 ** np.arange(100)
    np.testing.assert_allclose(thr, expected, rtol=0, atol=1e-9)
    assert gen.sensors[0].delta == pytest.approx(70.0 - 60.0 * 0.999**100, abs=1e-9)


@pytest.mark.parametrize(
    ("update", "moved"),
    [("action", 0.001 * 60.0), ("action_inputs", (1.0 - 0.999**100) * 60.0)],
)
def test_per_action_threshold_is_the_actions_start_value_then_learns_the_mean(update, moved):
    gen = _gen(update)
    first = _threshold_trace(gen, np.full((100, 1), 70.0))
    np.testing.assert_array_equal(first, np.full(100, 10.0))  # Eq. 1 sees delta0 throughout
    second = _threshold_trace(gen, np.full((100, 1), 20.0))
    np.testing.assert_allclose(second, np.full(100, 10.0 + moved), rtol=0, atol=1e-12)


def test_per_action_threshold_uses_the_whole_actions_mean_over_streamed_inputs():
    gen = _gen("action")
    gen.begin_action()
    for value in (90.0, 50.0, 70.0, 30.0):  # mean 60
        gen.observe([value])
    gen.end_action()
    gen.evaluate_action(np.full((3, 1), 20.0))
    assert gen.sensors[0].delta == pytest.approx(10.0 + 0.001 * 50.0, abs=1e-12)


def test_action_scope_restarts_every_action_from_delta0():
    gen = _gen("input", "action")
    for _ in range(3):
        thr = _threshold_trace(gen, np.full((50, 1), 80.0))
        assert thr[0] == 10.0


def test_episode_scope_restarts_at_begin_episode_only():
    gen = _gen("input", "episode")
    gen.evaluate_action(np.full((50, 1), 80.0))
    moved = gen.sensors[0].delta
    assert moved > 10.0
    assert _threshold_trace(gen, np.full((5, 1), 80.0))[0] == moved  # no restart mid-episode
    gen.begin_episode()
    assert gen.sensors[0].delta == 10.0
    run = _gen("input", "run")
    run.evaluate_action(np.full((50, 1), 80.0))
    before = run.sensors[0].delta
    run.begin_episode()
    assert run.sensors[0].delta == before  # the run scope never restarts


def test_episode_scope_drops_the_last_episodes_pending_per_action_update():
    gen = _gen("action", "episode")
    gen.evaluate_action(np.full((10, 1), 80.0))
    gen.begin_episode()
    assert _threshold_trace(gen, np.full((5, 1), 80.0))[0] == 10.0


def test_begin_episode_inside_an_action_is_refused():
    gen = _gen("input", "episode")
    gen.begin_action()
    with pytest.raises(sgreward.ActionStateError):
        gen.begin_episode()


def test_frozen_generator_keeps_its_threshold_under_per_action_updates():
    gen = _gen("action_inputs")
    gen.evaluate_action(np.full((10, 1), 80.0))
    gen.freeze()
    gen.evaluate_action(np.full((10, 1), 80.0))
    assert gen.sensors[0].delta == 10.0


VALID_READINGS = [
    (u, s)
    for u, s in itertools.product(
        ("input", "action", "action_inputs"), ("run", "episode", "action")
    )
    if s != "action" or u == "input"
]


@pytest.mark.parametrize("update", ["action", "action_inputs"])
def test_a_per_action_update_with_the_action_scope_is_refused(update):
    # The threshold would restart from delta0 before its update is used: Eq. 3 switched off.
    with pytest.raises(ConfigError, match=r"never uses Eq\. 3"):
        CONFIG.replace(delta_update=update, delta_scope="action")
    with pytest.raises(ConfigError, match=r"never uses Eq\. 3"):
        RewardGenerator([HOT], delta_update=update, delta_scope="action")
    with pytest.raises(ConfigError, match=r"never uses Eq\. 3"):
        ReferenceGenerator([], delta_update=update, delta_scope="action")


@pytest.mark.parametrize(("update", "scope"), VALID_READINGS)
def test_reference_engine_follows_every_reading(update, scope):
    cfg = CONFIG.replace(delta_update=update, delta_scope=scope)
    fast = RewardGenerator.from_config(cfg)
    ref = ReferenceGenerator.from_config(cfg)
    rng = np.random.default_rng(3)
    for k in range(6):
        if k == 3:
            fast.begin_episode()
            ref.begin_episode()
        level = np.array([8.0, 70.0, 0.0]) if k % 2 else np.array([2.0, 20.0, 1.0])
        block = level + np.outer(rng.uniform(-0.5, 0.5, 100), [1.0, 0.0, 0.0])
        a, b = fast.evaluate_action(block), ref.evaluate_action(block)
        np.testing.assert_allclose(a.evaluations, b.evaluations, rtol=0, atol=1e-9)
        assert a.reward == pytest.approx(b.reward, abs=1e-9)
    for sf, sr in zip(fast.sensors, ref.sensors, strict=True):
        assert sf.delta == pytest.approx(sr.delta, abs=1e-9)


def test_readings_round_trip_through_toml_and_are_validated():
    cfg = CONFIG.replace(delta_update="action", delta_scope="episode")
    import tomllib

    again = config_from_dict(tomllib.loads(dump_config(cfg)))
    assert again == cfg
    with pytest.raises(ConfigError, match="delta_scope must be one of run, episode, action"):
        CONFIG.replace(delta_scope="trial")
    with pytest.raises(ConfigError, match="delta_update"):
        config_from_dict({**tomllib.loads(dump_config(CONFIG)), "delta_update": 3})
    with pytest.raises(ConfigError, match="truncation"):
        Interpretation(truncation="never")


@pytest.mark.parametrize("kind", ["paved", "uneven", "hot", "both"])
def test_detour_maps_vary_only_the_open_squares(kind):
    paper, grid = named_map("paper"), named_map(f"detours-{kind}")
    cell = {"paved": ".", "uneven": "Z", "hot": "Y", "both": "X"}[kind]
    for r, row in enumerate(paper.cells):
        for c, ch in enumerate(row):
            name = f"{r + 1}{'abcdefghi'[c]}"
            assert grid.cells[r][c] == (cell if name in OPEN_DETOUR_SQUARES else ch), name
    assert grid.ideal_path() == paper.ideal_path()  # down at b, up at f, 16 moves
    assert all(paper.danger(parse_square(s)) > 0 for s in ("2b", "3b", "5b", "6b", "2f", "3f"))


def test_terminal_truncation_changes_learning_and_both_loops_agree():
    grid = named_map("paper")
    base = ExperimentSettings(
        trials=40, max_steps=8, probes=2, readings=Interpretation(truncation="bootstrap")
    )
    cut = dataclasses.replace(base, readings=Interpretation(truncation="terminal"))
    a = run_one("PropSGR", 1, cut, CONFIG, grid, compiled=True)
    b = run_one("PropSGR", 1, cut, CONFIG, grid, compiled=False)
    np.testing.assert_array_equal(a.returns, b.returns)
    assert a.greedy_path == b.greedy_path
    boot = run_one("PropSGR", 1, base, CONFIG, grid, compiled=True)
    assert not np.array_equal(boot.returns, a.returns)  # the Q-targets differ


def test_compiled_loop_restarts_thresholds_per_episode_as_the_python_loop():
    cfg = CONFIG.replace(delta_update="action_inputs", delta_scope="episode")
    settings = ExperimentSettings(trials=8, max_steps=30, probes=2)
    grid = named_map("paper")
    a = run_one("PrevSGR", 4, settings, cfg, grid, compiled=True)
    b = run_one("PrevSGR", 4, settings, cfg, grid, compiled=False)
    np.testing.assert_array_equal(a.returns, b.returns)
    np.testing.assert_array_equal(a.actions, b.actions)


# ------------------------------------------------------------- the eight results
def _record(ideal=True, converged=True, at=50, means=None):
    return {
        "reached_goal": converged,
        "ideal": ideal,
        "converged": converged,
        "converged_at": at,
        "branch_means": means or {},
    }


PROP = {"((3,b),up)": -1.0, "((5,b),down)": -0.7, "((3,f),up)": -0.6, "((5,f),down)": -1.0}
PREV = {"((3,b),up)": -0.75, "((5,b),down)": -0.87, "((3,f),up)": -0.64, "((5,f),down)": -0.82}


def _methods(n=10):
    seeds = [str(s) for s in range(n)]
    return {
        "Manual1": {"per_seed": {s: _record(at=40) for s in seeds}},
        "Manual2": {"per_seed": {s: _record(at=45) for s in seeds}},
        "PrevSGR": {"per_seed": {s: _record(ideal=False, at=60, means=PREV) for s in seeds}},
        "PropSGR": {"per_seed": {s: _record(at=55, means=PROP) for s in seeds}},
    }


def test_all_eight_results_hold_on_the_papers_story():
    out = results(_methods(), list(range(10)))
    assert list(out) == list(RESULTS)
    assert all(r["holds"] and r["seeds_holding"] == 10 for r in out.values())


@pytest.mark.parametrize(
    ("key", "design", "change"),
    [
        ("R1", "PropSGR", {"branch_means": {**PROP, "((5,b),down)": -1.1}}),
        ("R2", "PropSGR", {"branch_means": {**PROP, "((3,f),up)": -1.1}}),
        ("R3", "PrevSGR", {"branch_means": {**PREV, "((3,b),up)": -0.9}}),
        ("R4", "PrevSGR", {"branch_means": {**PREV, "((3,f),up)": -0.9}}),
        ("R5", "Manual2", {"converged": False}),
        ("R6", "Manual1", {"converged_at": 70}),
        ("R7", "PropSGR", {"ideal": False}),
        ("R8", "PrevSGR", {"ideal": True}),
    ],
)
def test_each_result_fails_where_three_seeds_break_it(key, design, change):
    methods = _methods()
    for seed in ("0", "1", "2"):  # 7 of 10 < 8 of 10
        methods[design]["per_seed"][seed] = {**methods[design]["per_seed"][seed], **change}
    out = results(methods, list(range(10)))
    assert out[key]["seeds_holding"] == 7
    assert out[key]["holds"] is False
    assert out["R1" if key != "R1" else "R2"]["holds"] is True


def test_a_result_whose_design_was_not_run_is_unknown():
    methods = _methods()
    del methods["PrevSGR"]
    out = results(methods, list(range(10)))
    assert out["R3"]["holds"] is None
    assert out["R8"]["holds"] is None
    assert out["R5"]["holds"] is None
    assert out["R1"]["holds"] is True


def test_readings_rank_by_results_held_then_by_score():
    readings = [(7, 0.1), (8, 0.3), (8, 0.2), (6, 0.01)]
    ranked = sorted(readings, key=lambda r: rank_key(*r))
    assert ranked == [(8, 0.2), (8, 0.3), (7, 0.1), (6, 0.01)]


def test_a_result_holds_in_8_of_10_seeds_and_in_all_of_3():
    assert [seeds_needed(n) for n in (1, 3, 5, 10, 20)] == [1, 3, 4, 8, 16]


def test_never_converging_counts_as_latest():
    methods = _methods()
    for rec in methods["PropSGR"]["per_seed"].values():
        rec["converged_at"] = None
    assert results(methods, list(range(10)))["R6"]["holds"] is True
    for rec in methods["Manual1"]["per_seed"].values():
        rec["converged_at"] = None
    assert results(methods, list(range(10)))["R6"]["seeds_holding"] == 0


# ------------------------------------------------------------- a gap the readings cannot close
def test_known_gap_a_converged_agents_temperature_threshold_flips_prevsgr():
    """Where Eq. 3's threshold learns over the run, an agent that walks the ideal path
    teaches its temperature threshold the mean of its actions' temperatures: 26.25 degrees
    on every map of the family (13 normal actions, 4f->3f and 2f->2g half hot, 3f->2f hot).
    Eq. 1 then rates 70 degrees E_M = 0.238, and Eq. 12 gives M_E = 0.273 at gamma_e = 0.02,
    above Eq. 15's sign change at 0.223: the temperature's weight turns negative and the
    weighted average rates the two-danger ((3,b),up) below the one-danger ((5,b),down),
    against Table 5 (R3). The paper's own temperature evaluations (0.197-0.219) need a
    threshold of about 20, the normal temperature."""
    grid = named_map("detours-paved")
    path = grid.ideal_path()
    rng = np.random.default_rng(0)
    means = [sensor_block(grid, a, b, False, rng)[:, 1].mean() for a, b in itertools.pairwise(path)]
    fixed_point = float(np.mean(means))  # delta_update = "action": delta -> the mean of means
    assert fixed_point == pytest.approx(26.25)
    e_m = float(magnitude(70.0, fixed_point, 100.0, 0.08))
    m_e = 0.5 * 0.98**100 + e_m * (1 - 0.98**100)  # Eq. 12 from 0.5 over 100 inputs
    x = sgreward.WeightedAverageIntegration()
    sign_change = (math.pi / 2 - x.x3) / x.x2 / 2  # cos(x2 (M'+1) + x3) = 0, M_E = (M'+1)/2
    assert e_m == pytest.approx(0.2377, abs=1e-4)
    assert m_e > sign_change == pytest.approx(0.2231, abs=1e-4)
    two = x(np.array([0.118, m_e]), np.array([True, True]))  # ((3,b),up): vibration, heat
    one = x(np.array([0.116, 0.5]), np.array([True, False]))  # ((5,b),down): vibration
    assert two < one  # R3 fails
    # At the normal temperature's threshold the paper's ranking comes back.
    e_20 = float(magnitude(70.0, 20.0, 100.0, 0.08))
    m_20 = 0.5 * 0.98**100 + e_20 * (1 - 0.98**100)
    assert m_20 == pytest.approx(0.2166, abs=1e-4)
    assert x(np.array([0.118, m_20]), np.array([True, True])) > one


@pytest.mark.parametrize(
    ("update", "scope", "gamma_e"),
    [
        ("action", "run", 0.0267),
        ("action", "run", 0.008),
        ("input", "episode", 0.0237),
        ("input", "action", 0.0267),
    ],
)
def test_known_gap_no_threshold_scope_gives_r3_with_the_papers_evaluations(update, scope, gamma_e):
    """Table 6 ranks ((3,b),up) above ((5,b),down) (R3) because its evaluations lie between
    ((5,b),down)'s vibration (0.088) and Eq. 15's sign change (0.223): vibration 0.115,
    temperature 0.197. Driven by Eq. 3 on PrevSGR's own route, a threshold over the run
    learns that route's mean temperature, 32.5 degrees, and the temperature evaluation ends
    above the sign change: R3 fails at the closest tables' gamma_e, and holds at the
    default's only because a slow Eq. 12 lifts every evaluation above 0.223 too. A threshold
    that restarts every trial (or action) stays near delta0 at b, where the temperature
    evaluation falls below the vibration one: R3 fails. Measured with the shipped config and
    sensor model."""
    example = load_example("r3_thresholds")  # drives the generator along PrevSGR's route
    m = example.measure(update, scope, gamma_e, trials=300)
    two, one = m["two"], m["one"]  # ((3,b),up), ((5,b),down): mean (M*, M_E vib, M_E temp)
    x = sgreward.WeightedAverageIntegration()
    sign_change = (math.pi / 2 - x.x3) / x.x2 / 2
    assert pytest.approx(sign_change) == example.SIGN_CHANGE
    paper_two = x(np.array([0.115371, 0.196597]), np.array([True, True]))
    assert paper_two > x(np.array([0.087702, 0.5]), np.array([True, False]))  # the paper's R3
    assert two[1] == pytest.approx(one[1], abs=0.01)  # one threshold: equal vibration M_E
    if scope == "run":
        assert m["thresholds"][1] == pytest.approx(32.5, abs=0.5)  # the route's mean
        assert two[2] > sign_change
        if gamma_e > 0.02:
            assert two[1] < sign_change  # weights of opposite signs
            assert not m["r3"]
        else:
            assert two[1] > sign_change  # both weights negative: an average again
            assert m["r3"]  # R3 holds ...
            assert one[1] > 2 * 0.087702  # ... with ((5,b),down)'s vibration 2.9 times the paper's
    else:  # near delta0 at b: heat is rated more dangerous than vibration
        assert two[2] < two[1]
        assert not m["r3"]
