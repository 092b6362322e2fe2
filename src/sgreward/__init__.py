"""sgreward: Self-Generation of Reward from sensor evaluations.

The reference implementation of SGR with the logarithmic integration of multiple sensor
evaluations (Ono, Kurashige et al., "Self-Generation of Reward by Logarithmic
Transformation of Multiple Sensor Evaluations", Artificial Life and Robotics 28(2), 2023).

The package follows the paper's system diagram: indicators (:mod:`sgreward.indicators`,
Eqs. 1-11) -> sensor evaluation (:mod:`sgreward.sensor`, Eqs. 2-12) -> integration
(:mod:`sgreward.integration`, Eqs. 13-17) -> reward (:mod:`sgreward.generator`).
"""

from sgreward import envs
from sgreward.config import SGRConfig, dump_config, load_config, paper_config
from sgreward.engines import ENGINES, SGRGenerator, make_generator
from sgreward.errors import (
    ActionStateError,
    ConfigError,
    MapError,
    SensorInputError,
    SGRError,
)
from sgreward.generator import DEFAULT_GAMMA_E, ActionEvaluation, ActionTrace, RewardGenerator
from sgreward.indicators import combine, magnitude, no_input, predictability
from sgreward.integration import Integration, LogarithmicIntegration, WeightedAverageIntegration
from sgreward.predictors import (
    LastValuePredictor,
    LinearARPredictor,
    Predictor,
    PredictorSpec,
    SVRPredictor,
)
from sgreward.sensor import SensorSpec, SensorState

__version__ = "0.1.0"

__all__ = [
    "DEFAULT_GAMMA_E",
    "ENGINES",
    "ActionEvaluation",
    "ActionStateError",
    "ActionTrace",
    "ConfigError",
    "Integration",
    "LastValuePredictor",
    "LinearARPredictor",
    "LogarithmicIntegration",
    "MapError",
    "Predictor",
    "PredictorSpec",
    "RewardGenerator",
    "SGRConfig",
    "SGRError",
    "SGRGenerator",
    "SVRPredictor",
    "SensorInputError",
    "SensorSpec",
    "SensorState",
    "WeightedAverageIntegration",
    "__version__",
    "combine",
    "dump_config",
    "envs",
    "load_config",
    "magnitude",
    "make_generator",
    "no_input",
    "paper_config",
    "predictability",
]
