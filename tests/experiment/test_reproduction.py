"""The reproduction: designs, probes, determinism, atomic output, CLI."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import sgreward
from sgreward import LogarithmicIntegration
from sgreward.cli import main
from sgreward.envs import default_map, named_map
from sgreward.experiment import ExperimentSettings, run_experiment, run_one
from sgreward.experiment._paper import PAPER_REWARDS, manual2_noise_free
from sgreward.experiment.probes import branch_transition
from sgreward.experiment.report import write_reproduction
from sgreward.experiment.settings import PAPER_BRANCHES, Interpretation

GRID = default_map()
#: Probes from copies of the final state (fresh sensor noise), whatever the default reading.
FRESH = Interpretation(probe="final_state")
CONFIG = sgreward.paper_config()
#: The other table-consistent reconstruction of Fig. 2: danger only at the branch squares.
BRANCH_ONLY = named_map("branch-only")


def test_branch_transitions_match_the_papers_labels():
    # ((3,b),up): the robot at (4,b) moves up into (3,b).
    assert branch_transition(GRID, "((3,b),up)") == ((3, 1), (2, 1), 0)
    assert branch_transition(GRID, "((5,f),down)") == ((3, 5), (4, 5), 1)
    assert branch_transition(GRID, "((1,a),up)") is None  # off the map / wall


def test_manual1_branch_rewards_equal_table4_exactly():
    run = run_one("Manual1", 0, ExperimentSettings(trials=5, probes=3), CONFIG, GRID)
    for label, paper in PAPER_REWARDS["Manual1"].items():
        np.testing.assert_allclose(
            run.branch_probes(FRESH)[label].rewards, paper, rtol=0, atol=1e-12
        )


def test_manual2_means_are_near_the_noise_free_values():
    run = run_one("Manual2", 1, ExperimentSettings(trials=5, probes=200), CONFIG, GRID)
    terrain = {
        "((3,b),up)": (True, True),
        "((5,b),down)": (True, False),
        "((3,f),up)": (False, True),
        "((5,f),down)": (True, True),
    }
    for label, (uneven, hot) in terrain.items():
        mean = run.branch_probes(FRESH)[label].rewards.mean()
        assert abs(mean - manual2_noise_free(uneven, hot)) < 0.02, label
        # ... and the paper's Manual2 column lies within the same band.
        assert abs(PAPER_REWARDS["Manual2"][label] - manual2_noise_free(uneven, hot)) < 0.02


def test_propsgr_rewards_follow_eq16_from_its_own_evaluations():
    run = run_one("PropSGR", 0, ExperimentSettings(trials=8, probes=4), CONFIG, GRID)
    integ = LogarithmicIntegration(rho=CONFIG.logarithmic.rho)
    for probe in run.branch_probes(FRESH).values():
        assert probe.evaluations is not None
        assert probe.active is not None
        expected = -0.05 + integ(probe.evaluations, probe.active)
        np.testing.assert_allclose(probe.rewards, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("method", ["Manual1", "Manual2"])
def test_manual_designs_learn_the_ideal_path(method):
    settings = ExperimentSettings(trials=1000, probes=1, seeds=(0, 1, 2), methods=(method,))
    result = run_experiment(settings, CONFIG, GRID, jobs=1, progress=False)
    ideal = len(GRID.ideal_path()) - 1
    for run in result.runs:
        assert run.ideal, (run.seed, run.greedy_path)
        assert abs(run.actions[-100:].mean() - ideal) <= 0.1 * ideal


@pytest.mark.parametrize(("jobs", "compiles"), [(1, 0), (2, 1)])
def test_with_workers_the_parent_compiles_the_kernels_once_first(monkeypatch, jobs, compiles):
    from sgreward.experiment import runner

    calls = []
    real = runner._compile_once
    monkeypatch.setattr(runner, "_compile_once", lambda *a: calls.append(a) or real(*a))
    settings = ExperimentSettings(trials=2, probes=1, seeds=(0,), methods=("PropSGR",))
    run_experiment(settings, CONFIG, GRID, jobs=jobs, progress=False)
    assert len(calls) == compiles


def test_interrupted_write_leaves_no_partial_summary(tmp_path, monkeypatch):
    settings = ExperimentSettings(trials=3, probes=1, seeds=(0,), methods=("Manual1",))
    result = run_experiment(settings, CONFIG, GRID, progress=False)

    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("sgreward.experiment._plots.plot_paths", boom)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        write_reproduction(result, out)
    assert list(out.iterdir()) == []  # neither a summary nor a leftover temporary folder


def test_cli_smoke(tmp_path, capsys):
    out = tmp_path / "results"
    status = main(
        ["reproduce", "--trials", "8", "--seeds", "2", "--out", str(out), "--no-progress"]
    )
    assert status == 0
    for name in (
        "summary.json",
        "tables.md",
        "actions_per_trial.png",
        "paths.png",
        "actions_per_trial.csv",
        "probes.csv",
        "config.toml",
        "run.json",
    ):
        assert (out / name).stat().st_size > 0, name
    assert sgreward.load_config(out / "config.toml") == CONFIG
    text = (out / "tables.md").read_text()
    assert "Table 7" in text
    assert "-1.017360" in text  # the paper's value beside ours
    assert "PropSGR" in capsys.readouterr().out


def test_cli_unwritable_out_fails_before_work(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    status = main(
        ["reproduce", "--trials", "100000", "--out", str(blocker / "sub"), "--no-progress"]
    )
    assert status == 2
    assert "cannot write results" in capsys.readouterr().err


def test_cli_bad_map_names_file_line_and_column(tmp_path, capsys):
    bad = tmp_path / "bad.txt"
    bad.write_text("S . Q G\n")
    status = main(["reproduce", "--trials", "1", "--map", str(bad), "--out", str(tmp_path / "o")])
    assert status == 2
    err = capsys.readouterr().err
    assert f"{bad}:1:5" in err


def test_cli_help_explains():
    with pytest.raises(SystemExit) as info:
        main(["reproduce", "--help"])
    assert info.value.code == 0


def test_settings_validation():
    with pytest.raises(sgreward.ConfigError, match="trials must be >= 1"):
        ExperimentSettings(trials=0)
    with pytest.raises(sgreward.ConfigError, match=r"methods must be one of .*, got 'Manual3'"):
        ExperimentSettings(methods=("Manual3",))


def _path_and_stay_values(grid, gamma_e):
    """Discounted value of walking ``grid``'s ideal path, and of bumping a wall forever.

    The path is walked ten times first, so that the thresholds and predictors know it.
    """
    from sgreward.envs import sensor_block

    gen = sgreward.RewardGenerator.from_config(CONFIG.replace(gamma_e=gamma_e))
    rng = np.random.default_rng(0)
    path = grid.ideal_path()
    for _ in range(10):
        rewards = [
            -0.05 + gen.evaluate_action(sensor_block(grid, a, b, False, rng)).reward
            for a, b in itertools.pairwise(path)
        ]
    value_path = sum(0.99**t * r for t, r in enumerate(rewards)) + 0.99 ** (len(rewards) - 1) * 1.0
    bump = gen.evaluate_action(sensor_block(grid, grid.start, grid.start, True, rng))
    assert bump.reward == 0.0  # a collision is not danger under Table 3's parameters
    return value_path, -0.05 / (1 - 0.99)


@pytest.mark.parametrize("gamma_e", [0.02, 0.005])
def test_known_gap_staying_beats_the_ideal_path_under_propsgr(gamma_e):
    """Why PropSGR does not learn the path on the default map (README, "What does not").

    A wall bump is never rated dangerous, so staying at the start is worth
    -0.05 / (1 - 0.99) = -5, while walking the ideal path, even after ten traversals have
    taught the thresholds and predictors what it feels like, is worth less.
    """
    value_path, value_stay = _path_and_stay_values(GRID, gamma_e)
    assert value_path < value_stay


def test_branch_only_map_is_as_consistent_with_the_tables_as_the_default():
    for label in PAPER_BRANCHES:
        transition = branch_transition(BRANCH_ONLY, label)
        assert transition is not None
        assert transition == branch_transition(GRID, label)
        entered = transition[1]
        assert BRANCH_ONLY.terrain(entered) == GRID.terrain(entered), label
    assert BRANCH_ONLY.ideal_path() == GRID.ideal_path()
    assert BRANCH_ONLY.path_danger(BRANCH_ONLY.ideal_path()) == 2
    assert GRID.path_danger(GRID.ideal_path()) == 10


def test_on_the_branch_only_map_the_ideal_path_beats_staying():
    value_path, value_stay = _path_and_stay_values(BRANCH_ONLY, 0.02)
    assert value_path > value_stay


def test_on_the_branch_only_map_propsgr_learns_the_ideal_path_at_the_papers_rho():
    """Fig. 4's claim for PropSGR holds at rho = 1 on this reconstruction (one seed)."""
    assert CONFIG.logarithmic.rho == 1.0
    run = run_one("PropSGR", 0, ExperimentSettings(probes=2), CONFIG, BRANCH_ONLY)
    assert run.ideal
    assert abs(run.actions[-100:].mean() - 16) <= 1.6  # converged: within 10%


def test_cli_compile_loads_or_compiles_every_kernel(capsys):
    assert main(["compile"]) == 0
    assert "kernels compiled (or loaded from the cache)" in capsys.readouterr().out
