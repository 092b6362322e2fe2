"""sgreward: Self-Generation of Reward from sensor evaluations.

The reference implementation of SGR with the logarithmic integration of multiple sensor
evaluations (Ono, Kurashige et al., "Self-Generation of Reward by Logarithmic
Transformation of Multiple Sensor Evaluations", Artificial Life and Robotics 28(2), 2023).

The package follows the paper's system diagram: indicators (:mod:`sgreward.core.indicators`,
Eqs. 1-11) -> sensor evaluation (:mod:`sgreward.core.sensor`, Eqs. 2-12) -> integration
(:mod:`sgreward.core.integration`, Eqs. 13-17) -> reward (:mod:`sgreward.core.generator`).

Public names are imported on first use (PEP 562), so ``import sgreward`` and the command
line start in milliseconds; ``import sgreward.envs`` registers the Gymnasium environments.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.3.0"

#: Where each public name lives.
_EXPORTS: dict[str, str] = {
    "DEFAULT_GAMMA_E": "sgreward.core.generator",
    "ENGINES": "sgreward.engines",
    "ActionEvaluation": "sgreward.core.generator",
    "ActionStateError": "sgreward.errors",
    "ActionTrace": "sgreward.core.generator",
    "ConfigError": "sgreward.errors",
    "Integration": "sgreward.core.integration",
    "LastValuePredictor": "sgreward.core.predictors",
    "LinearARPredictor": "sgreward.core.predictors",
    "LogarithmicIntegration": "sgreward.core.integration",
    "MapError": "sgreward.errors",
    "Predictor": "sgreward.core.predictors",
    "PredictorSpec": "sgreward.core.predictors",
    "RewardGenerator": "sgreward.core.generator",
    "SGRConfig": "sgreward.config",
    "SGRError": "sgreward.errors",
    "SGRGenerator": "sgreward.engines",
    "SVRPredictor": "sgreward.core.predictors",
    "SensorInputError": "sgreward.errors",
    "SensorSpec": "sgreward.core.sensor",
    "SensorState": "sgreward.core.generator",
    "WeightedAverageIntegration": "sgreward.core.integration",
    "calibrate": "sgreward.calibration.fit",
    "fit_calibration": "sgreward.calibration.fit",
    "combine": "sgreward.core.indicators",
    "dump_config": "sgreward.config",
    "load_config": "sgreward.config",
    "magnitude": "sgreward.core.indicators",
    "make_generator": "sgreward.engines",
    "no_input": "sgreward.core.indicators",
    "paper_config": "sgreward.config",
    "predictability": "sgreward.core.indicators",
}
_SUBMODULES = ("envs",)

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
    "calibrate",
    "combine",
    "dump_config",
    "envs",
    "fit_calibration",
    "load_config",
    "magnitude",
    "make_generator",
    "no_input",
    "paper_config",
    "predictability",
]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
    elif name in _SUBMODULES:
        value = importlib.import_module(f"sgreward.{name}")
    else:
        raise AttributeError(f"module 'sgreward' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


if TYPE_CHECKING:  # the names as mypy and IDEs see them
    from sgreward import envs
    from sgreward.calibration.fit import calibrate, fit_calibration
    from sgreward.config import SGRConfig, dump_config, load_config, paper_config
    from sgreward.core.generator import (
        DEFAULT_GAMMA_E,
        ActionEvaluation,
        ActionTrace,
        RewardGenerator,
    )
    from sgreward.core.indicators import combine, magnitude, no_input, predictability
    from sgreward.core.integration import (
        Integration,
        LogarithmicIntegration,
        WeightedAverageIntegration,
    )
    from sgreward.core.predictors import (
        LastValuePredictor,
        LinearARPredictor,
        Predictor,
        PredictorSpec,
        SVRPredictor,
    )
    from sgreward.core.sensor import SensorSpec
    from sgreward.engines import ENGINES, SGRGenerator, make_generator
    from sgreward.errors import (
        ActionStateError,
        ConfigError,
        MapError,
        SensorInputError,
        SGRError,
    )
