"""The paper's path-learning experiment (section 4): designs, runs, report, figures."""

from sgreward.experiment.runner import ExperimentResult, RunResult, run_experiment, run_one
from sgreward.experiment.settings import METHODS, PAPER_BRANCHES, ExperimentSettings

__all__ = [
    "METHODS",
    "PAPER_BRANCHES",
    "ExperimentResult",
    "ExperimentSettings",
    "RunResult",
    "run_experiment",
    "run_one",
]
