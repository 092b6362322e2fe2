"""The reading switches of the reproduction, each on a hand-checkable case, and the fidelity
score on a hand-made summary (README, "How we read the paper")."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import sgreward
from sgreward import (
    ConfigError,
    PredictorSpec,
    RewardGenerator,
    SensorSpec,
    dump_config,
    paper_config,
)
from sgreward.envs import named_map, sensor_block
from sgreward.experiment import ExperimentSettings, run_one
from sgreward.experiment._paper import PAPER_EVALUATIONS, PAPER_REWARDS
from sgreward.experiment.fidelity import fidelity
from sgreward.experiment.probes import branch_transition, probe_key
from sgreward.experiment.settings import (
    PAPER_BRANCHES,
    Interpretation,
    experiment_config,
    readings_from_dict,
    readings_toml,
)

PAPER = named_map("paper")
MINIMAL = named_map("minimal")
CONFIG = sgreward.paper_config()


def _collision_evaluation(duration: str) -> tuple[float, bool]:
    gen = RewardGenerator.from_config(CONFIG)
    rng = np.random.default_rng(0)
    start = PAPER.start
    for _ in range(3):  # a few ordinary moves first
        gen.evaluate_action(sensor_block(PAPER, start, start, False, rng))
    block = sensor_block(PAPER, start, start, True, rng, collision_duration=duration)
    result = gen.evaluate_action(block)
    k = CONFIG.sensor_names.index("collision")
    return float(result.evaluations[k]), bool(result.active[k])


def test_a_whole_action_collision_indicates_danger_a_second_half_one_cannot():
    # Whole action: mu = 1 from the first input, above Eq. 1's midpoint (1 + 0.5) / 2, so
    # E_M < 0.5 at every input and M_E falls below 0.5 (Eq. 12).
    whole, active = _collision_evaluation("whole")
    assert active
    assert whole < 0.5
    # Second half: mu climbs to 0.5 only at the last input, never above 0.75: no danger.
    half, active = _collision_evaluation("second_half")
    assert not active
    assert half == 0.5


def test_the_collision_reading_reaches_the_block_and_is_validated():
    rng = np.random.default_rng(1)
    start = PAPER.start
    whole = sensor_block(PAPER, start, start, True, rng, collision_duration="whole")
    half = sensor_block(PAPER, start, start, True, rng, collision_duration="second_half")
    assert whole[:, 2].tolist() == [1.0] * 100
    assert half[:, 2].tolist() == [0.0] * 50 + [1.0] * 50
    with pytest.raises(ConfigError, match="collision"):
        Interpretation(collision="forever")


def test_label_readings_name_the_entered_or_the_starting_square():
    # ((3,b),up): "entered" moves from (4,b) into (3,b); "start" moves from (3,b) into (2,b).
    assert branch_transition(PAPER, "((3,b),up)", "entered") == ((3, 1), (2, 1), 0)
    assert branch_transition(PAPER, "((3,b),up)", "start") == ((2, 1), (1, 1), 0)
    assert branch_transition(PAPER, "((5,f),down)", "start") == ((4, 5), (5, 5), 1)


def test_the_minimal_map_is_the_eight_squares_tables_4_to_7_fix_under_label_start():
    dangerous = {
        (r, c)
        for r in range(MINIMAL.n_rows)
        for c in range(MINIMAL.n_cols)
        if not MINIMAL.is_wall((r, c)) and any(MINIMAL.terrain((r, c)).values())
    }
    wanted = {(2, 1): "xy", (1, 1): "xy", (4, 1): "x", (5, 1): "x",
              (2, 5): "y", (1, 5): "y", (4, 5): "xy", (5, 5): "xy"}  # fmt: skip
    assert dangerous == set(wanted)
    for pos, kinds in wanted.items():
        terrain = MINIMAL.terrain(pos)
        assert terrain["uneven"] == ("x" in kinds), pos
        assert terrain["hot"] == ("y" in kinds), pos
    for label in PAPER_BRANCHES:  # both squares of every tabulated action are dangerous
        origin, entered, _ = branch_transition(MINIMAL, label, "start")
        assert MINIMAL.terrain(origin) == MINIMAL.terrain(entered), label
    assert MINIMAL.ideal_path() == PAPER.ideal_path()


def test_raw_units_keep_a_steady_hot_stream_predictable_range_units_do_not():
    """Issue 9's argument: epsilon = 0.1 of temperature's range is 10 degrees, so after a
    20 -> 70 jump the range-units SVR may predict a steady 70 anywhere inside its tube."""
    jump = np.repeat([20.0, 70.0], 50)[:, None]
    steady = np.full((100, 1), 70.0)
    worst = {}
    for units in ("raw", "range"):
        spec = SensorSpec("temperature", 0.0, 100.0, delta0=80.0,  # Eq. 1 stays quiet at 70
                          predictor=PredictorSpec(units=units))  # fmt: skip
        gen = RewardGenerator([spec])
        gen.evaluate_action(jump)
        trace = gen.evaluate_action(steady, trace=True).trace
        assert trace is not None
        assert trace.e_m.min() >= 0.5
        error = np.nanmax(np.abs(trace.prediction[:, 0] - 70.0))
        worst[units] = (error, float(trace.e_p.min()))
    error, e_p = worst["raw"]
    assert error <= 0.1 + 1e-3  # inside the raw tube, 0.1 degree (to libsvm's tolerance)
    assert e_p > 0.99
    error, e_p = worst["range"]
    assert error > 1.0  # degrees: the range tube is 10 degrees wide
    assert e_p < 0.5  # exp(-D^2 / 20): "unpredictable"


def test_probe_timings_measure_the_final_state_or_the_last_trials():
    settings = ExperimentSettings(trials=40, probes=4, seeds=(0,), methods=("Manual1",))
    run = run_one("Manual1", 0, settings, CONFIG, PAPER)
    final = run.probes[probe_key("entered", "final_state")]
    assert all(p.rewards.size == 4 for p in final.values())  # 4 probes per branch action
    last = run.probes[probe_key("entered", "last_trials")]
    for label, probe in last.items():  # rewards the agent received, at most `probes` of them
        assert 1 <= probe.rewards.size <= 4
        np.testing.assert_allclose(probe.rewards, PAPER_REWARDS["Manual1"][label], atol=1e-12)
    assert set(run.probes) == {probe_key(r, t) for r in ("entered", "start")
                               for t in ("final_state", "last_trials")}  # fmt: skip


def _hand_tables(offset: float) -> dict[str, object]:
    """Tables 5-7 of the paper, every reward and M_E shifted by ``offset``."""
    tables: dict[str, object] = {}
    names = ("vibration", "temperature", "collision")
    for method in ("PrevSGR", "PropSGR"):
        rewards = {label: {"median": v + offset, "mean": v + offset, "std": 0.0, "n": 1}
                   for label, v in PAPER_REWARDS[method].items()}  # fmt: skip
        evaluations = {
            label: dict(zip(names, [e + offset if e != 0.5 else 0.5 for e in row], strict=True))
            for label, row in PAPER_EVALUATIONS[method].items()
        }
        tables[method] = {"rewards": rewards, "evaluations": evaluations}
    for method in ("Manual1", "Manual2"):
        rewards = {label: {"median": v, "mean": v, "std": 0.0, "n": 1}
                   for label, v in PAPER_REWARDS[method].items()}  # fmt: skip
        tables[method] = {"rewards": rewards, "evaluations": {}}
    return tables


def _methods(ideal: dict[str, float], first_fast: dict[str, int]) -> dict[str, object]:
    out = {}
    for method, share in ideal.items():
        curve = [200.0] * first_fast[method] + [16.0] * 10
        out[method] = {
            "converged": True,
            "reached_goal_fraction": 1.0,
            "ideal_path_fraction": share,
            "actions_per_trial_mean": curve,
        }
    return out


def test_fidelity_of_a_hand_made_summary():
    methods = _methods(
        {"Manual1": 1.0, "Manual2": 1.0, "PrevSGR": 0.0, "PropSGR": 1.0},
        {"Manual1": 50, "Manual2": 60, "PrevSGR": 90, "PropSGR": 70},
    )
    exact = fidelity(_hand_tables(0.0), methods)
    assert exact["reward_mae"] == {"PrevSGR": 0.0, "PropSGR": 0.0}
    assert exact["evaluation_mae"] == {"PrevSGR": 0.0, "PropSGR": 0.0}
    assert exact["manual2_mae"] == 0.0
    assert exact["table4_exact"] is True
    assert exact["score"] == 0.0
    assert exact["claims"] == {"all_converge": True, "manual_faster": True,
                               "prevsgr_deviates": True, "propsgr_ideal": True}  # fmt: skip
    shifted = fidelity(_hand_tables(0.1), methods)
    assert shifted["reward_mae"] == {"PrevSGR": 0.1, "PropSGR": 0.1}
    assert shifted["evaluation_mae"] == {"PrevSGR": 0.1, "PropSGR": 0.1}
    assert shifted["score"] == pytest.approx(0.1)
    # PropSGR faster than Manual2: not "manual_faster"; PrevSGR ideal in 2 of 10 seeds: it
    # does not deviate in >= 90% of the seeds
    slow = _methods(
        {"Manual1": 1.0, "Manual2": 1.0, "PrevSGR": 0.2, "PropSGR": 0.8},
        {"Manual1": 50, "Manual2": 80, "PrevSGR": 90, "PropSGR": 70},
    )
    claims = fidelity(_hand_tables(0.0), slow)["claims"]
    assert claims == {"all_converge": True, "manual_faster": False,
                      "prevsgr_deviates": False, "propsgr_ideal": False}  # fmt: skip


def test_a_missing_branch_leaves_the_score_undefined():
    tables = _hand_tables(0.0)
    del tables["PropSGR"]["rewards"]["((3,b),up)"]  # type: ignore[index]
    fid = fidelity(tables, {})
    assert fid["reward_mae"]["PropSGR"] is None
    assert fid["score"] is None


def test_readings_change_the_run_only_where_they_should():
    base = ExperimentSettings(trials=15, probes=2, seeds=(0,), methods=("PropSGR",))
    runs = {}
    for collision in ("second_half", "whole"):
        settings = dataclasses.replace(base, readings=Interpretation(collision=collision))
        runs[collision] = run_one("PropSGR", 0, settings, CONFIG, PAPER)
    # the agent's walk is the same until its first wall bump; the rewards then differ
    assert runs["whole"].returns.tolist() != runs["second_half"].returns.tolist()


def test_experiment_config_parses_the_file_once(tmp_path, monkeypatch):
    path = tmp_path / "c.toml"
    path.write_text(dump_config(paper_config()) + "\n" + readings_toml(Interpretation(map="x")))
    import sgreward.config as config_module

    calls = []
    real = config_module.read_toml
    monkeypatch.setattr(config_module, "read_toml", lambda p: calls.append(p) or real(p))
    config, readings = experiment_config(path)
    assert len(calls) == 1
    assert config == paper_config()
    assert readings.map == "x"


def test_the_default_readings_are_the_shipped_paper_toml_ones():
    _, shipped = experiment_config()
    assert Interpretation() == shipped
    assert readings_from_dict(None) == shipped  # a config without an [experiment] table
