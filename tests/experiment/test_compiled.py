"""The compiled training loop against the Python loop through the Gymnasium wrappers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import sgreward
from sgreward import PredictorSpec
from sgreward.agents.qlearning import QLearningAgent, epsilon_schedule
from sgreward.engines import make_generator
from sgreward.envs import default_map, named_map
from sgreward.experiment import ExperimentSettings, run_one
from sgreward.experiment.compiled import supports_compiled, train_sgr_compiled
from sgreward.experiment.probes import BranchRecorder
from sgreward.experiment.runner import _train_python, make_env
from sgreward.experiment.settings import PAPER_BRANCHES

CONFIG = sgreward.paper_config()
GRIDS = {
    "default": default_map(),
    "branch-only": named_map("branch-only"),
}


def _trained(method, grid, settings, compiled):
    """(actions, returns, Q-table, env, branch record) after training one design, either loop."""
    wrapped = make_env(method, grid, CONFIG, settings.max_steps, 7, "fast")
    agent = QLearningAgent(grid.n_rows * grid.n_cols, 4, np.random.default_rng(11), 0.3, 0.99)
    obs, _ = wrapped.reset(seed=5)
    recorder = BranchRecorder(grid, PAPER_BRANCHES, 5, 3)
    if compiled:
        eps = np.array([epsilon_schedule(t) for t in range(settings.trials)])
        terminal = settings.readings.truncation == "terminal"
        actions, returns = train_sgr_compiled(
            wrapped.unwrapped, wrapped.generator, agent, eps, recorder, terminal
        )
    else:
        actions, returns = _train_python(wrapped, obs, agent, settings, grid.n_cols, recorder)

    return actions, returns, agent.q, wrapped, recorder


@pytest.mark.parametrize("map_name", list(GRIDS))
@pytest.mark.parametrize("method", ["PrevSGR", "PropSGR"])
def test_compiled_loop_is_bit_identical_to_the_python_loop(method, map_name):
    settings = ExperimentSettings(trials=25)
    grid = GRIDS[map_name]
    a = _trained(method, grid, settings, compiled=True)
    b = _trained(method, grid, settings, compiled=False)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[2], b[2])
    assert a[0].sum() > 1000  # a real workload: predictors fitted, thresholds moved
    for sa, sb in zip(a[3].generator.sensors, b[3].generator.sensors, strict=True):
        assert sa.delta == sb.delta
        assert sa.d == sb.d
        np.testing.assert_array_equal(sa.history, sb.history)
    for field in ("reward", "evaluations", "active", "seen"):  # the learning record too
        np.testing.assert_array_equal(getattr(a[4], field), getattr(b[4], field))
    assert a[4].seen.sum() > 0
    # The env's noise stream and the agent's exploration stream advanced alike.
    assert a[3].unwrapped.np_random.random() == b[3].unwrapped.np_random.random()


def test_run_one_results_do_not_depend_on_the_loop():
    settings = ExperimentSettings(trials=20, probes=3)
    grid = GRIDS["default"]
    a = run_one("PropSGR", 2, settings, CONFIG, grid, compiled=True)
    b = run_one("PropSGR", 2, settings, CONFIG, grid, compiled=False)
    assert a.actions.tolist() == b.actions.tolist()
    np.testing.assert_array_equal(a.returns, b.returns)
    assert a.greedy_path == b.greedy_path
    assert a.probes.keys() == b.probes.keys()
    for key, by_label in a.probes.items():  # every reading, the learning record included
        assert by_label.keys() == b.probes[key].keys(), key
        for label, probe in by_label.items():
            np.testing.assert_array_equal(probe.rewards, b.probes[key][label].rewards)
            np.testing.assert_array_equal(probe.evaluations, b.probes[key][label].evaluations)
            np.testing.assert_array_equal(probe.active, b.probes[key][label].active)


def test_supports_compiled_only_what_it_reproduces():
    assert supports_compiled(make_generator(CONFIG, "logarithmic", "fast"))
    assert supports_compiled(make_generator(CONFIG, "weighted_average", "fast"))
    assert not supports_compiled(make_generator(CONFIG, "logarithmic", "reference"))
    swapped = CONFIG.replace(sensors=(CONFIG.sensors[1], CONFIG.sensors[0], CONFIG.sensors[2]))
    assert not supports_compiled(make_generator(swapped, "logarithmic", "fast"))


@pytest.mark.parametrize("kind", ["linear", "last"])
def test_every_predictor_kind_runs_compiled_with_the_python_loops_numbers(kind):
    vib = dataclasses.replace(CONFIG.sensors[0], predictor=PredictorSpec(kind=kind, window=3))
    other = CONFIG.replace(sensors=(vib, *CONFIG.sensors[1:]))
    assert supports_compiled(make_generator(other, "logarithmic", "fast"))
    settings = ExperimentSettings(trials=5, probes=2)
    a = run_one("PropSGR", 0, settings, other, GRIDS["default"], compiled=True)
    b = run_one("PropSGR", 0, settings, other, GRIDS["default"], compiled=False)
    assert a.actions.tolist() == b.actions.tolist()
    np.testing.assert_array_equal(a.returns, b.returns)


def test_compiled_loop_handles_per_sensor_predictor_settings():
    """Different L, H and a numeric gamma per sensor: still the Python loop's numbers."""
    vib, temp, coll = CONFIG.sensors
    sensors = (
        dataclasses.replace(vib, predictor=PredictorSpec(window=3, history=50)),
        dataclasses.replace(temp, predictor=PredictorSpec(window=7, history=120, gamma=0.5)),
        coll,
    )
    config = CONFIG.replace(sensors=sensors)
    settings = ExperimentSettings(trials=12, probes=2)
    a = run_one("PrevSGR", 4, settings, config, GRIDS["default"], compiled=True)
    b = run_one("PrevSGR", 4, settings, config, GRIDS["default"], compiled=False)
    assert a.actions.tolist() == b.actions.tolist()
    np.testing.assert_array_equal(a.returns, b.returns)
    for key, by_label in a.probes.items():
        for label, probe in by_label.items():
            np.testing.assert_array_equal(probe.rewards, b.probes[key][label].rewards)


def test_compiled_loop_clips_readings_beyond_a_sensors_range_as_the_wrapper_does():
    """A vibration max of 3 (uneven squares read 8): both loops saturate alike (Eq. 1-3)."""
    vib = dataclasses.replace(CONFIG.sensors[0], max=3.0, delta0=2.0)
    config = CONFIG.replace(sensors=(vib, *CONFIG.sensors[1:]))
    settings = ExperimentSettings(trials=15, probes=2)
    a = run_one("PropSGR", 3, settings, config, GRIDS["default"], compiled=True)
    b = run_one("PropSGR", 3, settings, config, GRIDS["default"], compiled=False)
    assert a.actions.tolist() == b.actions.tolist()
    np.testing.assert_array_equal(a.returns, b.returns)
