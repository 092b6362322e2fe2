"""SGR configuration in TOML: sensors, integration, ``gamma_e``, predictor.

A config file looks like ``configs/paper.toml`` (the paper's values)::

    gamma_e = 0.02                      # Eq. 12
    delta_update = "input"              # Eq. 3 at every input, or once per "action"
    delta_scope = "run"                 # thresholds restart per "episode" or "action"

    [integration]
    method = "logarithmic"              # or "weighted_average"
    [integration.logarithmic]           # Eq. 16
    rho = 1.0
    [integration.weighted_average]      # Eq. 15
    x1 = 2.0
    x2 = 2.4
    x3 = 0.5
    x4 = 1.1

    [predictor]                         # Eqs. 5-6, the default of every sensor
    kind = "svr"
    window = 5
    history = 100

    [[sensor]]                          # Eqs. 1-8, one table per sensor
    name = "vibration"
    min = 0.0
    max = 10.0
    n = 0.08
    delta0 = 5.0
    beta = 0.001
    s = 20.0
    k = 250.0
    gamma_t = 0.9
    # [sensor.predictor] overrides fields of [predictor] for this sensor

Every field is checked; an error names the file, the table and the field, e.g.
``bad.toml: sensor 'vibration': n must be > 0, got -1``.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

from sgreward._toml import dumps
from sgreward._validation import (
    check_choice,
    check_name,
    check_number,
    check_threshold_reading,
    check_work,
    config_error,
    decode_text,
)
from sgreward.core.generator import DEFAULT_GAMMA_E
from sgreward.core.integration import (
    Integration,
    LogarithmicIntegration,
    WeightedAverageIntegration,
)
from sgreward.core.predictors import PredictorSpec
from sgreward.core.sensor import SensorSpec
from sgreward.core.state import DELTA_SCOPES, DELTA_UPDATES
from sgreward.errors import ConfigError
from sgreward.registry import (
    BUILTIN_INTEGRATIONS,
    CONFIG_TABLES,
    EXPERIMENT_TABLE,
    INTEGRATIONS,
    integration_class,
)

__all__ = [
    "SGRConfig",
    "config_from_dict",
    "config_in_file",
    "config_to_dict",
    "dump_config",
    "load_config",
    "paper_config",
    "read_toml",
]

_PREDICTOR_FIELDS = tuple(f.name for f in dataclasses.fields(PredictorSpec))
_SENSOR_FIELDS = tuple(f.name for f in dataclasses.fields(SensorSpec) if f.name != "predictor")
#: Sensor fields written only when set (beyond the paper: Eq. 1's direction, a ROS 2 bag's
#: topic and field), so that a config without them is written as before (TOML has no null).
_SENSOR_OPTIONAL: dict[str, object] = {"direction": "above", "topic": None, "field": None}
#: The top-level keys of a config file (:data:`sgreward.registry.CONFIG_TABLES`); the
#: ``[experiment]`` table is the experiment's, validated by
#: :func:`sgreward.experiment.settings.readings_from_dict`, not by the SGR config.
_TOP_FIELDS = CONFIG_TABLES
_SCALARS = ("gamma_e", "delta_update", "delta_scope")
T = TypeVar("T")


@dataclass(frozen=True)
class SGRConfig:
    """A validated SGR configuration.

    Attributes:
        sensors: The sensors, in column order.
        gamma_e: Discount rate of Eq. 12.
        delta_update: When Eq. 3 updates the thresholds
            (:data:`~sgreward.core.state.DELTA_UPDATES`).
        delta_scope: When the thresholds restart from ``delta0``
            (:data:`~sgreward.core.state.DELTA_SCOPES`).
        integration: Name of the integration used by default.
        logarithmic: Parameters of the proposed integration (Eq. 16).
        weighted_average: Parameters of the prior integration (Eq. 15).
        extra_integrations: Parameters of other registered integrations
            (:func:`sgreward.registry.register_integration`), one instance each.
        source: The file the config was read from, if any.
    """

    sensors: tuple[SensorSpec, ...]
    gamma_e: float = DEFAULT_GAMMA_E
    delta_update: str = "input"
    delta_scope: str = "run"
    integration: str = "logarithmic"
    logarithmic: LogarithmicIntegration = field(default_factory=LogarithmicIntegration)
    weighted_average: WeightedAverageIntegration = field(default_factory=WeightedAverageIntegration)
    extra_integrations: tuple[Any, ...] = ()
    source: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if not self.sensors:
            raise config_error("SGRConfig", "sensor", "at least one [[sensor]] is needed")
        names = [s.name for s in self.sensors]
        for name in names:
            check_name("SGRConfig", "name", name)
        for name in names:
            if names.count(name) > 1:
                raise config_error("SGRConfig", "name", f"sensor name {name!r} appears twice")
        check_number("SGRConfig", "gamma_e", self.gamma_e, gt=0, le=1, why="Eq. 12's rate")
        check_threshold_reading(
            "SGRConfig", self.delta_update, self.delta_scope, DELTA_UPDATES, DELTA_SCOPES
        )
        check_work("SGRConfig", self.sensors)
        check_choice("SGRConfig", "method", self.integration, tuple(INTEGRATIONS))
        extra = [getattr(m, "name", None) for m in self.extra_integrations]
        for method, key in zip(self.extra_integrations, extra, strict=True):
            cls = integration_class(key)
            if cls is None or key in BUILTIN_INTEGRATIONS or type(method) is not cls:
                raise config_error(
                    "SGRConfig", "method", f"extra_integrations: {method!r} is not registered"
                )
            if extra.count(key) > 1:
                raise config_error("SGRConfig", "method", f"integration {key!r} appears twice")

    @property
    def sensor_names(self) -> tuple[str, ...]:
        """Names of the sensors, in column order."""
        return tuple(s.name for s in self.sensors)

    def integration_method(self, name: str | None = None) -> Integration:
        """The configured integration ``name`` (default: the config's own choice)."""
        chosen = self.integration if name is None else name
        if chosen == "logarithmic":
            return self.logarithmic
        if chosen == "weighted_average":
            return self.weighted_average
        for method in self.extra_integrations:
            if method.name == chosen:
                return method  # type: ignore[no-any-return]
        check_choice("SGRConfig", "method", chosen, tuple(INTEGRATIONS))
        # a registered method's defaults
        return INTEGRATIONS[chosen]()  # type: ignore[no-any-return]

    def replace(self, **changes: Any) -> SGRConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def with_predictor(self, **changes: Any) -> SGRConfig:
        """A copy with fields of every sensor's predictor changed (validated again).

        As a sweep's ``predictor.<field>`` does: ``config.with_predictor(kind="linear")``.
        """
        sensors = tuple(
            dataclasses.replace(s, predictor=dataclasses.replace(s.predictor, **changes))
            for s in self.sensors
        )
        return self.replace(sensors=sensors)


def _table(data: object, name: str) -> Mapping[str, Any]:
    if not isinstance(data, Mapping):
        raise ConfigError(f"[{name}] must be a table, got {type(data).__name__}", table=name)
    return data


def _check_keys(data: Mapping[str, Any], allowed: tuple[str, ...], table: str) -> None:
    for key in data:
        if key not in allowed:
            raise ConfigError(
                f"{table}: unknown field {key!r} (allowed: {', '.join(allowed)})",
                table=table,
                field=key,
                detail=f"unknown field {key!r} (allowed: {', '.join(allowed)})",
            )


def _build(factory: Callable[..., T], table: str, **kwargs: Any) -> T:
    try:
        return factory(**kwargs)
    except ConfigError as exc:
        if factory is SGRConfig:
            table = "integration" if exc.field == "method" else "top level"
        raise ConfigError(
            f"{table}: {exc.detail}", table=table, field=exc.field, detail=exc.detail
        ) from None


def config_from_dict(data: Mapping[str, Any], source: str | None = None) -> SGRConfig:
    """Validate a parsed TOML document (see the module docstring for its layout).

    Raises:
        ConfigError: Naming the table and the field of the first problem found.
    """
    _check_keys(data, _TOP_FIELDS, "top level")
    default_predictor = dict(_table(data.get("predictor", {}), "predictor"))
    _check_keys(default_predictor, _PREDICTOR_FIELDS, "predictor")
    _build(PredictorSpec, "predictor", **default_predictor)

    raw_sensors = data.get("sensor", [])
    if not isinstance(raw_sensors, list) or not raw_sensors:
        raise ConfigError(
            "no sensors: add one [[sensor]] table per sensor", table="sensor", field="sensor"
        )
    sensors = []
    for number, raw in enumerate(raw_sensors, start=1):
        entry = dict(_table(raw, f"sensor #{number}"))
        name = entry.get("name")
        table = f"sensor {name!r}" if isinstance(name, str) else f"sensor #{number}"
        if "name" not in entry:
            raise ConfigError(f"{table}: name is missing", table=table, field="name")
        if isinstance(name, str):  # printable: it is written into TOML, CSV and messages
            _build(check_name, table, owner="sensor", field="name", name=name)
        predictor = dict(default_predictor)
        override = dict(_table(entry.pop("predictor", {}), f"{table}.predictor"))
        _check_keys(override, _PREDICTOR_FIELDS, f"{table}.predictor")
        predictor.update(override)
        _check_keys(entry, _SENSOR_FIELDS, table)
        for required in ("min", "max"):
            if required not in entry:
                raise ConfigError(f"{table}: {required} is missing", table=table, field=required)
        spec_predictor = _build(PredictorSpec, f"{table}.predictor", **predictor)
        sensors.append(_build(SensorSpec, table, predictor=spec_predictor, **entry))

    integ = dict(_table(data.get("integration", {}), "integration"))
    _check_keys(integ, ("method", *INTEGRATIONS), "integration")
    kwargs: dict[str, Any] = {}
    extra = []
    for key, cls in INTEGRATIONS.items():
        if key not in BUILTIN_INTEGRATIONS and key not in integ:
            continue  # another registered method: kept only where its table is given
        params = dict(_table(integ.get(key, {}), f"integration.{key}"))
        allowed = tuple(f.name for f in dataclasses.fields(cls))
        _check_keys(params, allowed, f"integration.{key}")
        method = _build(cls, f"integration.{key}", **params)
        if key in BUILTIN_INTEGRATIONS:
            kwargs[key] = method
        else:
            extra.append(method)
    if extra:
        kwargs["extra_integrations"] = tuple(extra)
    if "method" in integ:
        kwargs["integration"] = integ["method"]
    for key in _SCALARS:
        if key in data:
            kwargs[key] = data[key]
    return _build(
        SGRConfig,
        "top level",
        sensors=tuple(sensors),
        source=source,
        **kwargs,
    )


def read_toml(path: str | Path) -> dict[str, Any]:
    """The parsed TOML document of a config file (UTF-8, a byte-order mark allowed).

    Raises:
        ConfigError: If the file is missing, not UTF-8 or not TOML, naming the file.
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read config: {exc.strerror}", file=str(p)) from None
    try:
        return tomllib.loads(decode_text(raw))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}", file=str(p)) from None
    except RecursionError:
        raise ConfigError(f"{p}: not valid TOML: nested too deeply", file=str(p)) from None
    except ValueError as exc:  # not UTF-8
        raise ConfigError(f"{p}: {exc}", file=str(p)) from None


def config_in_file(data: Mapping[str, Any], path: str | Path) -> SGRConfig:
    """Validate the parsed document of the file ``path``; errors start with the path.

    Raises:
        ConfigError: As :func:`config_from_dict`, the message prefixed with ``path``.
    """
    p = Path(path)
    try:
        return config_from_dict(data, source=str(p))
    except ConfigError as exc:
        raise ConfigError(
            f"{p}: {exc}", file=str(p), table=exc.table, field=exc.field, detail=exc.detail
        ) from None


def load_config(path: str | Path) -> SGRConfig:
    """Read and validate an SGR config file.

    Args:
        path: A TOML file laid out as in the module docstring.

    Raises:
        ConfigError: If the file is missing, is not UTF-8 (a byte-order mark is fine), is
            not TOML, or any field is invalid; the message starts with the file's path.
    """
    p = Path(path)
    return config_in_file(read_toml(p), p)


def paper_config() -> SGRConfig:
    """The configuration of the paper's experiment (``configs/paper.toml``, shipped)."""
    ref = resources.files("sgreward").joinpath("configs", "paper.toml")
    with resources.as_file(ref) as path:
        return load_config(path)


def config_to_dict(config: SGRConfig) -> dict[str, Any]:
    """The config as the TOML document :func:`config_from_dict` reads back to an equal one."""
    doc: dict[str, Any] = {key: getattr(config, key) for key in _SCALARS}
    integration: dict[str, Any] = {"method": config.integration}
    methods: tuple[Any, ...] = (
        config.logarithmic,
        config.weighted_average,
        *config.extra_integrations,
    )
    for method in methods:  # frozen dataclasses, each with its registry name
        integration[method.name] = dataclasses.asdict(method)
    doc["integration"] = integration
    doc["sensor"] = [
        {
            **{
                name: getattr(spec, name)
                for name in _SENSOR_FIELDS
                if name not in _SENSOR_OPTIONAL or getattr(spec, name) != _SENSOR_OPTIONAL[name]
            },
            "predictor": {name: getattr(spec.predictor, name) for name in _PREDICTOR_FIELDS},
        }
        for spec in config.sensors
    ]
    return doc


def dump_config(config: SGRConfig) -> str:
    """The config as TOML text that :func:`load_config` reads back to an equal config."""
    return dumps(config_to_dict(config))


def split_document(data: Mapping[str, Any]) -> tuple[dict[str, Any], object]:
    """A parsed config file as ``(the SGR config's tables, the [experiment] table or None)``."""
    sgr = {k: v for k, v in data.items() if k != EXPERIMENT_TABLE}
    return sgr, data.get(EXPERIMENT_TABLE)
