"""One registry per concept: integrations, predictors and the experiment's readings.

Everything that lists these concepts derives from here: the config's validation and its
TOML (:mod:`sgreward.config`), the saved generator files (:mod:`sgreward.core._savefile`),
the command line's choices (``sgreward evaluate --integration``) and the engines.

Adding an integration method touches its own module and one line here (or one call of
:func:`register_integration` from outside the package): a frozen dataclass whose fields are
its constants (they become the ``[integration.<name>]`` table), a ``name`` class variable
and ``__call__(evaluations, active=None)`` over the last axis, like
:class:`~sgreward.core.integration.LogarithmicIntegration`.
"""

from __future__ import annotations

import dataclasses
import importlib
from typing import Any

from sgreward.core.estimators import LastValuePredictor, LinearARPredictor, SVRPredictor
from sgreward.core.integration import (
    Integration,
    LogarithmicIntegration,
    WeightedAverageIntegration,
)
from sgreward.core.predictors import (
    PREDICTORS as _PREDICTOR_KINDS,
)

__all__ = [
    "BUILTIN_INTEGRATIONS",
    "CONFIG_TABLES",
    "EXPERIMENT_TABLE",
    "INTEGRATIONS",
    "PREDICTORS",
    "READINGS",
    "integration_class",
    "integration_names",
    "reading_choices",
    "register_integration",
]

#: Integration methods by their config name (``[integration] method``).
INTEGRATIONS: dict[str, type[Any]] = {
    "logarithmic": LogarithmicIntegration,
    "weighted_average": WeightedAverageIntegration,
}

#: The two methods of the paper: fields of :class:`~sgreward.config.SGRConfig` and the two
#: the compiled experiment loop and the reference engine implement.
BUILTIN_INTEGRATIONS: tuple[str, ...] = ("logarithmic", "weighted_average")

#: Predictor estimators by ``[predictor] kind``.
PREDICTORS: dict[str, type[Any]] = {
    "svr": SVRPredictor,
    "linear": LinearARPredictor,
    "last": LastValuePredictor,
}
assert tuple(PREDICTORS) == _PREDICTOR_KINDS, "registry.PREDICTORS != core.predictors.PREDICTORS"

#: The table of a config file that holds the experiment's readings.
EXPERIMENT_TABLE = "experiment"

#: The top-level keys of a config file: the SGR config's, then the experiment's table
#: (validated by :func:`sgreward.experiment.settings.readings_from_dict`).
CONFIG_TABLES: tuple[str, ...] = (
    "gamma_e",
    "delta_update",
    "delta_scope",
    "integration",
    "predictor",
    "sensor",
    EXPERIMENT_TABLE,
)

#: The experiment's readings (``[experiment]``): field -> where its choices live
#: (``module:NAME``, resolved on use so that a config can be read without gymnasium).
READINGS: dict[str, str] = {
    "label": "sgreward.experiment.probes:LABEL_READINGS",
    "collision": "sgreward.envs.path_grid:COLLISION_DURATIONS",
    "probe": "sgreward.experiment.probes:PROBE_TIMINGS",
    "map": "",  # a map name or file (sgreward.envs.maps.resolve_map)
    "truncation": "sgreward.experiment.settings:TRUNCATIONS",
}


def reading_choices(name: str) -> tuple[str, ...] | None:
    """The allowed values of the reading ``name`` (None: free text, as ``map``)."""
    where = READINGS[name]
    if not where:
        return None
    module, _, attr = where.partition(":")
    choices: tuple[str, ...] = getattr(importlib.import_module(module), attr)
    return choices


def integration_names() -> tuple[str, ...]:
    """The registered integration methods, in registration order."""
    return tuple(INTEGRATIONS)


def integration_class(name: object) -> type[Any] | None:
    """The registered class of ``name``, or None."""
    return INTEGRATIONS.get(name) if isinstance(name, str) else None


def register_integration(cls: type[Any]) -> type[Any]:
    """Register an integration method (usable as a class decorator).

    Raises:
        TypeError: If ``cls`` is not a dataclass with a ``name`` and a ``__call__``.
        ValueError: If another class holds the name already.
    """
    name = getattr(cls, "name", None)
    if not dataclasses.is_dataclass(cls) or not isinstance(name, str) or not callable(cls):
        raise TypeError("an integration is a dataclass with a str `name` and __call__")
    if not isinstance(cls(), Integration):
        raise TypeError(f"{cls.__name__} does not satisfy sgreward.Integration")
    if INTEGRATIONS.get(name, cls) is not cls:
        raise ValueError(f"integration {name!r} is registered already")
    INTEGRATIONS[name] = cls
    return cls
