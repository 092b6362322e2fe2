"""sgreward: Self-Generation of Reward from sensor evaluations.

The reference implementation of SGR with the logarithmic integration of multiple sensor
evaluations (Ono, Kurashige et al., "Self-Generation of Reward by Logarithmic
Transformation of Multiple Sensor Evaluations", Artificial Life and Robotics 28(2), 2023).

The package follows the paper's system diagram: indicators (:mod:`sgreward.core.indicators`,
Eqs. 1-11) -> sensor evaluation (:mod:`sgreward.core.sensor`, Eqs. 2-12) -> integration
(:mod:`sgreward.core.integration`, Eqs. 13-17) -> reward (:mod:`sgreward.core.generator`).

The public names (``__all__``) are generated from one table, :data:`_API`, and imported on
first use (PEP 562). ``import sgreward`` registers the Gymnasium environments
``"sgreward/PathGrid-v0"`` and ``"sgreward/SensorAnt-v0"`` by entry-point string (neither
environment's module, nor MuJoCo, is imported until one is made).
"""

# ruff: noqa: F401  (the TYPE_CHECKING imports re-export the generated __all__)
from __future__ import annotations

import importlib
import warnings
from typing import TYPE_CHECKING, Any

from sgreward._envs_registration import register_envs
from sgreward._version import __version__

register_envs()  # the Gymnasium ids, on import

#: The public API: name -> the module that defines it (``None``: a subpackage).
_API: dict[str, str | None] = {
    "RewardGenerator": "sgreward.core.generator",
    "ActionEvaluation": "sgreward.core.generator",
    "ActionTrace": "sgreward.core.generator",
    "SGRGenerator": "sgreward.engines",
    "make_generator": "sgreward.engines",
    "SGRConfig": "sgreward.config",
    "load_config": "sgreward.config",
    "dump_config": "sgreward.config",
    "paper_config": "sgreward.config",
    "SensorSpec": "sgreward.core.sensor",
    "PredictorSpec": "sgreward.core.predictors",
    "SVRPredictor": "sgreward.core.estimators",
    "LinearARPredictor": "sgreward.core.estimators",
    "LastValuePredictor": "sgreward.core.estimators",
    "LogarithmicIntegration": "sgreward.core.integration",
    "WeightedAverageIntegration": "sgreward.core.integration",
    "calibrate": "sgreward.calibration.fit",
    "fit_calibration": "sgreward.calibration.fit",
    "SGRError": "sgreward.errors",
    "ConfigError": "sgreward.errors",
    "SensorInputError": "sgreward.errors",
    "ActionStateError": "sgreward.errors",
    "MapError": "sgreward.errors",
    "envs": None,
}

#: Where each public name lives (generated from :data:`_API`).
_EXPORTS: dict[str, str] = {name: mod for name, mod in _API.items() if mod is not None}
__all__ = sorted(["__version__", *_API])


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
    elif name in _API:
        value = importlib.import_module(f"sgreward.{name}")
    else:
        raise AttributeError(f"module 'sgreward' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


if TYPE_CHECKING:  # the names as mypy and IDEs see them (a test checks them against _API)
    # `X as X` re-exports explicitly: mypy cannot evaluate the generated __all__, and under
    # --strict (no implicit re-export) user code would not see the names otherwise.
    from sgreward import envs as envs
    from sgreward.calibration.fit import calibrate as calibrate
    from sgreward.calibration.fit import fit_calibration as fit_calibration
    from sgreward.config import SGRConfig as SGRConfig
    from sgreward.config import dump_config as dump_config
    from sgreward.config import load_config as load_config
    from sgreward.config import paper_config as paper_config
    from sgreward.core.estimators import LastValuePredictor as LastValuePredictor
    from sgreward.core.estimators import LinearARPredictor as LinearARPredictor
    from sgreward.core.estimators import SVRPredictor as SVRPredictor
    from sgreward.core.generator import ActionEvaluation as ActionEvaluation
    from sgreward.core.generator import ActionTrace as ActionTrace
    from sgreward.core.generator import RewardGenerator as RewardGenerator
    from sgreward.core.integration import LogarithmicIntegration as LogarithmicIntegration
    from sgreward.core.integration import (
        WeightedAverageIntegration as WeightedAverageIntegration,
    )
    from sgreward.core.predictors import PredictorSpec as PredictorSpec
    from sgreward.core.sensor import SensorSpec as SensorSpec
    from sgreward.engines import SGRGenerator as SGRGenerator
    from sgreward.engines import make_generator as make_generator
    from sgreward.errors import ActionStateError as ActionStateError
    from sgreward.errors import ConfigError as ConfigError
    from sgreward.errors import MapError as MapError
    from sgreward.errors import SensorInputError as SensorInputError
    from sgreward.errors import SGRError as SGRError
