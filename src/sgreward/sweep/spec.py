"""Sweep files: a base config, the fields to vary, seeds and settings, validated on load.

A sweep file is TOML::

    [sweep]
    config = "paper"            # the base: "paper" (packaged) or a config file (relative
                                # to this file); its [experiment] table gives the readings
    seeds = 3                   # 3 means seeds 0, 1, 2; or a list [0, 5, 7]
    mode = "grid"               # "grid": every combination of the [vary] values;
                                # "one-at-a-time": the base, then each value alone
    methods = ["PrevSGR", "PropSGR"]  # optional (default: all four designs)

    [settings]                  # optional: ExperimentSettings fields (trials, probes, ...)
    trials = 1000

    [vary]                      # field = [values] or {start, stop, num[, log]}
    gamma_e = [0.005, 0.01]
    "integration.logarithmic.rho" = {start = 0.1, stop = 10, num = 3, log = true}
    "predictor.units" = ["range", "raw"]
    "experiment.collision" = ["second_half", "whole"]

Fields (every value is validated by the class that owns it):

* a config field by its TOML path: ``gamma_e``, ``integration.method``,
  ``integration.logarithmic.rho``, ``integration.weighted_average.x1``;
  ``predictor.<field>`` (every sensor's predictor), ``sensor.<name>.<field>`` and
  ``sensor.<name>.predictor.<field>``;
* a reading switch: ``experiment.label``, ``experiment.collision``, ``experiment.probe``,
  ``experiment.map`` (a map name or file);
* ``settings.<field>`` of :class:`~sgreward.experiment.ExperimentSettings`, including
  ``settings.methods`` (values are lists of designs) and ``settings.trials``.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from sgreward._validation import check_choice
from sgreward.config import SGRConfig, config_from_dict, read_toml
from sgreward.envs.maps import MAP_NAMES, GridMap, resolve_map
from sgreward.errors import ConfigError
from sgreward.experiment.settings import ExperimentSettings, readings_from_dict

__all__ = ["MODES", "Cell", "SweepSpec", "load_sweep", "sweep_from_dict"]

MODES = ("grid", "one-at-a-time")
_SWEEP_KEYS = ("config", "seeds", "mode", "methods", "name")
_MAX_CELLS = 100_000
_MAX_RANGE = 10_000
_MAX_SEEDS = 10_000
#: Most tasks (cells x seeds) of a sweep: a task takes 10 ms at the very least.
_MAX_TASKS = 1_000_000


@dataclass(frozen=True)
class Cell:
    """One combination of values of the varied fields, and what it runs.

    Attributes:
        index: Position in the sweep (the base of a one-at-a-time sweep is 0).
        values: ``{field: value}`` of the varied fields this cell sets (empty: the base).
        config: The SGR config.
        settings: Methods, seeds, trials and readings.
        grid: The map.
    """

    index: int
    values: dict[str, Any]
    config: SGRConfig
    settings: ExperimentSettings
    grid: GridMap

    @property
    def label(self) -> str:
        """``"field=value, ..."``, or ``"base"``."""
        return _label(self.values)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file.

    Attributes:
        source: The sweep file (None if built from a dict).
        mode: ``"grid"`` or ``"one-at-a-time"``.
        fields: The varied fields, in file order, with their values.
        cells: Every cell, in sweep order.
        seeds: The seeds (each cell runs every seed).
        digest: SHA-256 of the resolved sweep (base config, fields, values, seeds,
            settings), which the results folder is tied to.
    """

    source: str | None
    mode: str
    fields: dict[str, tuple[Any, ...]]
    cells: tuple[Cell, ...]
    seeds: tuple[int, ...]
    digest: str


def _show(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list | tuple):
        return "+".join(map(str, value))
    return str(value)


def _label(values: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={_show(v)}" for k, v in values.items()) or "base"


def _error(where: str, detail: str, field: str | None = None) -> ConfigError:
    return ConfigError(f"{where}: {detail}", field=field, detail=detail)


def _values(where: str, name: str, raw: object) -> tuple[Any, ...]:
    """A field's values: a non-empty list, or ``{start, stop, num[, log]}``."""
    if isinstance(raw, list):
        if not raw:
            raise _error(where, f"[vary] {name!r}: give at least one value", name)
        if len(raw) > _MAX_CELLS:
            raise _error(where, f"[vary] {name!r}: {len(raw)} values, at most {_MAX_CELLS}", name)
        return tuple(raw)
    if isinstance(raw, Mapping):
        unknown = sorted(set(raw) - {"start", "stop", "num", "log"})
        missing = sorted({"start", "stop", "num"} - set(raw))
        if unknown or missing:
            raise _error(
                where,
                f"[vary] {name!r}: a range is {{start, stop, num[, log]}}"
                + (f"; unknown {unknown}" if unknown else "")
                + (f"; missing {missing}" if missing else ""),
                name,
            )
        start, stop, num, log = raw["start"], raw["stop"], raw["num"], raw.get("log", False)
        if not all(isinstance(x, int | float) and not isinstance(x, bool) for x in (start, stop)):
            raise _error(where, f"[vary] {name!r}: start and stop must be numbers", name)
        if not (math.isfinite(start) and math.isfinite(stop)):
            raise _error(where, f"[vary] {name!r}: start and stop must be finite", name)
        if not isinstance(num, int) or isinstance(num, bool) or not 1 <= num <= _MAX_RANGE:
            raise _error(
                where, f"[vary] {name!r}: num must be an integer in [1, {_MAX_RANGE}]", name
            )
        if not isinstance(log, bool):
            raise _error(where, f"[vary] {name!r}: log must be true or false", name)
        if log and (start <= 0 or stop <= 0):
            raise _error(where, f"[vary] {name!r}: a log range needs start, stop > 0", name)
        points = np.geomspace(start, stop, num) if log else np.linspace(start, stop, num)
        return tuple(round(float(x), 12) for x in points)
    raise _error(where, f"[vary] {name!r}: give a list of values or {{start, stop, num}}", name)


def _set_config_field(data: dict[str, Any], field: str, value: Any) -> None:
    """Apply ``field = value`` to a parsed config document (``field`` a TOML path)."""
    parts = field.split(".")
    if parts[0] == "predictor" and len(parts) == 2:
        data.setdefault("predictor", {})[parts[1]] = value
        for sensor in data.get("sensor", []):  # per-sensor predictor tables too
            if isinstance(sensor, dict) and isinstance(sensor.get("predictor"), dict):
                sensor["predictor"][parts[1]] = value
        return
    if parts[0] == "sensor" and len(parts) in (3, 4):
        sensors = [s for s in data.get("sensor", []) if isinstance(s, dict)]
        match = [s for s in sensors if s.get("name") == parts[1]]
        if not match:
            names = [s.get("name") for s in sensors]
            raise ConfigError(f"no sensor {parts[1]!r} in the base config (sensors: {names})")
        target = match[0]
        if len(parts) == 4:
            if parts[2] != "predictor":
                raise ConfigError(f"{field!r}: expected sensor.NAME.predictor.FIELD")
            target = target.setdefault("predictor", {})
        target[parts[-1]] = value
        return
    if parts[0] == "sensor":
        raise ConfigError(f"{field!r}: expected sensor.NAME.FIELD or sensor.NAME.predictor.FIELD")
    table = data
    for part in parts[:-1]:
        table = table.setdefault(part, {})
        if not isinstance(table, dict):
            raise ConfigError(f"{field!r}: {part!r} is not a table in the base config")
    table[parts[-1]] = value


def _base_document(where: str, raw: object, folder: Path) -> tuple[dict[str, Any], str]:
    if raw is None or raw == "paper":
        ref = resources.files("sgreward").joinpath("configs", "paper.toml")
        with resources.as_file(ref) as packaged:
            return read_toml(packaged), "paper"
    if not isinstance(raw, str):
        raise _error(where, '[sweep] config must be "paper" or a config file path', "config")
    path = Path(raw) if Path(raw).is_absolute() else folder / raw
    return read_toml(path), str(path)


def _build_cell(
    where: str,
    index: int,
    values: dict[str, Any],
    base: dict[str, Any],
    settings: dict[str, Any],
    folder: Path,
) -> Cell:
    doc = copy.deepcopy(base)
    readings = dict(doc.pop("experiment", {}) or {})
    cell_settings = dict(settings)
    for field, value in values.items():
        head, _, rest = field.partition(".")
        if head == "experiment":
            readings[rest] = value
        elif head == "settings":
            cell_settings[rest] = value
        else:
            try:
                _set_config_field(doc, field, value)
            except ConfigError as exc:
                raise _error(where, f"[vary] {exc}", field) from None
    label = _label(values)
    try:
        config = config_from_dict(doc)
        reading = readings_from_dict(readings)
        map_ref = reading.map
        if map_ref not in MAP_NAMES and not Path(map_ref).is_absolute():
            reading = dataclasses.replace(reading, map=str(folder / map_ref))
        for key in ("seeds", "methods", "branches"):
            if key in cell_settings and isinstance(cell_settings[key], list):
                cell_settings[key] = tuple(cell_settings[key])
        allowed = {f.name for f in dataclasses.fields(ExperimentSettings)}
        unknown = sorted(set(cell_settings) - allowed)
        if unknown or "readings" in cell_settings:
            bad = unknown or ["readings"]
            raise ConfigError(f"settings: unknown field(s) {bad}; use experiment.* for readings")
        exp = ExperimentSettings(**cell_settings, readings=reading)
        grid = resolve_map(reading.map)
    except ConfigError as exc:
        raise _error(where, f"cell {label}: {exc}", exc.field) from None
    except TypeError as exc:
        raise _error(where, f"cell {label}: settings: {exc}") from None
    return Cell(index, dict(values), config, exp, grid)


def sweep_from_dict(data: Mapping[str, Any], source: str | None = None) -> SweepSpec:
    """Validate a parsed sweep document (layout in the module docstring).

    Args:
        data: The parsed TOML.
        source: The file it came from: relative paths are resolved against its folder.

    Raises:
        ConfigError: Naming the file, the table and the field of the first problem.
    """
    where = source or "sweep"
    folder = Path(source).parent if source else Path(".")
    unknown = sorted(set(data) - {"sweep", "settings", "vary"})
    if unknown:
        raise _error(where, f"unknown table(s) {unknown}; a sweep has [sweep], [settings], [vary]")
    head = data.get("sweep", {})
    settings = data.get("settings", {})
    vary = data.get("vary", {})
    for name, table in (("sweep", head), ("settings", settings), ("vary", vary)):
        if not isinstance(table, Mapping):
            raise _error(where, f"[{name}] must be a table", name)
    bad = sorted(set(head) - set(_SWEEP_KEYS))
    if bad:
        raise _error(where, f"[sweep]: unknown field(s) {bad} (allowed: {', '.join(_SWEEP_KEYS)})")
    mode = check_choice(where, "mode", head.get("mode", "grid"), MODES)
    raw_seeds = head.get("seeds", 3)
    if isinstance(raw_seeds, int) and not isinstance(raw_seeds, bool):
        if not 1 <= raw_seeds <= 10_000:
            raise _error(where, f"[sweep] seeds must be in [1, 10000], got {raw_seeds}", "seeds")
        seeds = tuple(range(raw_seeds))
    elif isinstance(raw_seeds, list) and raw_seeds:
        if len(raw_seeds) > _MAX_SEEDS:
            raise _error(
                where, f"[sweep] seeds: {len(raw_seeds)} seeds, at most {_MAX_SEEDS}", "seeds"
            )
        if not all(type(x) is int for x in raw_seeds):
            raise _error(where, "[sweep] seeds: a list of seeds holds integers only", "seeds")
        seeds = tuple(raw_seeds)
    else:
        raise _error(where, "[sweep] seeds must be a count or a non-empty list", "seeds")
    settings = dict(settings)
    if "seeds" in settings:
        raise _error(where, "[settings] seeds: set seeds in [sweep]", "seeds")
    settings["seeds"] = seeds
    if "methods" in head:
        settings["methods"] = head["methods"]
    fields = {str(k): _values(where, str(k), v) for k, v in vary.items()}
    _check_size(where, mode, fields, len(seeds))  # from the counts, before any enumeration
    base, base_name = _base_document(where, head.get("config"), folder)
    if mode == "grid":
        combos = list(itertools.product(*fields.values())) if fields else [()]
        value_sets = [dict(zip(fields, c, strict=True)) for c in combos]
    else:
        value_sets = [{}] + [{f: v} for f, vs in fields.items() for v in vs]
    cells = tuple(
        _build_cell(where, i, values, base, settings, folder) for i, values in enumerate(value_sets)
    )
    resolved = {
        "base": base,
        "base_name": base_name,
        "mode": mode,
        "fields": {k: list(v) for k, v in fields.items()},
        "settings": {k: list(v) if isinstance(v, tuple) else v for k, v in settings.items()},
    }
    digest = hashlib.sha256(json.dumps(resolved, sort_keys=True, default=str).encode()).hexdigest()
    return SweepSpec(source, mode, fields, cells, seeds, digest)


def sweep_size(mode: str, counts: Mapping[str, int]) -> int:
    """Cells of a sweep from its fields' value counts: their product (grid) or 1 + sum."""
    if mode == "grid":
        return math.prod(counts.values())
    return 1 + sum(counts.values())


def _check_size(where: str, mode: str, fields: Mapping[str, tuple[Any, ...]], n_seeds: int) -> None:
    counts = {k: len(v) for k, v in fields.items()}
    cells = sweep_size(mode, counts)
    if cells > _MAX_CELLS:
        how = " x ".join(f"{n} ({k})" for k, n in counts.items())
        if mode != "grid":
            how = "1 + " + " + ".join(f"{n} ({k})" for k, n in counts.items())
        raise _error(
            where,
            f"[vary]: {cells} cells in {mode} mode = {how}, at most {_MAX_CELLS}: vary fewer "
            "fields or fewer values",
            "vary",
        )
    if cells * n_seeds > _MAX_TASKS:
        raise _error(
            where,
            f"[sweep] seeds: {cells} cells x {n_seeds} seeds = {cells * n_seeds} tasks, at most "
            f"{_MAX_TASKS}: fewer seeds or cells",
            "seeds",
        )


def load_sweep(path: str | Path, overrides: Mapping[str, int] | None = None) -> SweepSpec:
    """Read and validate a sweep file.

    Args:
        path: The sweep file.
        overrides: ``seeds``, ``trials`` and ``probes`` to use instead of the file's (a
            quick try of a long sweep: ``sgreward sweep FILE --seeds 1 --trials 20``).

    Raises:
        ConfigError: If the file cannot be read, is not TOML, or anything in it is invalid;
            the message starts with the file's path.
    """
    data = read_toml(path)
    for key, value in (overrides or {}).items():
        table = "sweep" if key == "seeds" else "settings"
        section = data.setdefault(table, {})
        if not isinstance(section, dict):
            raise _error(str(path), f"[{table}] must be a table", table)
        section[key] = value
    return sweep_from_dict(data, source=str(path))
