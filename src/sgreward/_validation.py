"""Validation of config fields, shared by the whole package.

Config checks raise :class:`~sgreward.errors.ConfigError` with a message of the form
``"<owner>: <field> must be > 0, got -1"``. Sensor input has its own rules
(:mod:`sgreward.core.inputs`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal, overload

import numpy as np

from sgreward.errors import ConfigError

#: The largest finite float64.
FLOAT_MAX = float(np.finfo(np.float64).max)

__all__ = [
    "FLOAT_MAX",
    "check_integer",
    "check_name",
    "check_number",
    "check_sensor_names",
    "config_error",
    "decode_text",
]


def decode_text(data: bytes) -> str:
    """UTF-8 text of a config or map file; a leading UTF-8 byte-order mark is accepted.

    Raises:
        ValueError: ``"line L, column C: byte 0xXX is not UTF-8"`` for the first bad byte
            (the caller prefixes the file and raises its own error type).
    """
    bom = b"\xef\xbb\xbf"
    body = data[len(bom) :] if data.startswith(bom) else data
    try:
        return body.decode("utf-8")
    except UnicodeDecodeError as exc:
        at = exc.start + len(data) - len(body)  # offset in the file
        before = data[:at]
        line = before.count(b"\n") + 1
        column = at - (before.rfind(b"\n") + 1) + 1
        raise ValueError(
            f"line {line}, column {column}: byte 0x{data[at]:02x} is not UTF-8 "
            "(save the file as UTF-8)"
        ) from None


def config_error(owner: str, field: str, detail: str) -> ConfigError:
    """A :class:`ConfigError` ``"<owner>: <detail>"`` that remembers field and detail."""
    return ConfigError(f"{owner}: {detail}", field=field, detail=detail)


def _fail(owner: str, field: str, condition: str, value: object, why: str = "") -> ConfigError:
    reason = f" ({why})" if why else ""
    return config_error(owner, field, f"{field} must be {condition}, got {value!r}{reason}")


def check_number(
    owner: str,
    field: str,
    value: object,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    why: str = "",
) -> float:
    """Check that ``value`` is a finite real number within the given bounds.

    Args:
        owner: Who owns the field, for the message (e.g. ``"sensor 'vibration'"``).
        field: The field's name.
        value: The value to check.
        gt: Exclusive lower bound.
        ge: Inclusive lower bound.
        lt: Exclusive upper bound.
        le: Inclusive upper bound.
        why: Why the bounds are what they are, appended to the message.

    Returns:
        The value as a float.

    Raises:
        ConfigError: If the value is not a number, not finite or out of bounds.
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(owner, field, "a number", value)
    if isinstance(value, int) and not -FLOAT_MAX <= value <= FLOAT_MAX:
        raise _fail(owner, field, "finite", f"an integer of {len(str(abs(value)))} digits")
    if not math.isfinite(value):
        raise _fail(owner, field, "finite", value)
    if gt is not None and not value > gt:
        raise _fail(owner, field, f"> {gt:g}", value, why)
    if ge is not None and not value >= ge:
        raise _fail(owner, field, f">= {ge:g}", value, why)
    if lt is not None and not value < lt:
        raise _fail(owner, field, f"< {lt:g}", value, why)
    if le is not None and not value <= le:
        raise _fail(owner, field, f"<= {le:g}", value, why)
    return float(value)


def check_integer(
    owner: str, field: str, value: object, *, ge: int, le: int | None = None, why: str = ""
) -> int:
    """Check that ``value`` is an integer in ``[ge, le]`` (booleans are refused).

    Raises:
        ConfigError: If the value is not an integer or is out of bounds.
    """
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(owner, field, "an integer", value)
    if value < ge:
        raise _fail(owner, field, f">= {ge}", value, why)
    if le is not None and value > le:
        raise _fail(owner, field, f"<= {le}", value, why)
    return value


@overload
def check_choice(
    owner: str,
    field: str,
    value: object,
    allowed: tuple[str, ...],
    *,
    optional: Literal[False] = False,
    why: str = "",
) -> str: ...


@overload
def check_choice(
    owner: str,
    field: str,
    value: object,
    allowed: tuple[str, ...],
    *,
    optional: bool,
    why: str = "",
) -> str | None: ...


def check_choice(
    owner: str,
    field: str,
    value: object,
    allowed: tuple[str, ...],
    *,
    optional: bool = False,
    why: str = "",
) -> str | None:
    """Check that ``value`` is one of the strings ``allowed`` (or ``None``, if ``optional``).

    The one "must be one of" of the package: ``"<owner>: <field> must be one of a, b, got
    'x'"``, ``"must be None or one of"`` when optional, and `` (why)`` appended if given.

    Raises:
        ConfigError: Naming the field and the allowed values.
    """
    if optional and value is None:
        return None
    if not isinstance(value, str) or value not in allowed:
        choices = ("None or " if optional else "") + f"one of {', '.join(allowed)}"
        reason = f" ({why})" if why else ""
        raise config_error(owner, field, f"{field} must be {choices}, got {value!r}{reason}")
    return value


def check_threshold_reading(
    owner: str, update: object, scope: object, updates: tuple[str, ...], scopes: tuple[str, ...]
) -> tuple[str, str]:
    """Check Eq. 3's reading: ``delta_update`` in ``updates``, ``delta_scope`` in ``scopes``.

    A per-action update with the ``"action"`` scope is refused: the threshold would restart
    from ``delta0`` before its update is ever used, which switches Eq. 3 off.

    Raises:
        ConfigError: Naming the field.
    """
    check_choice(owner, "delta_update", update, updates)
    check_choice(owner, "delta_scope", scope, scopes)
    if scope == "action" and update != "input":
        raise config_error(
            owner,
            "delta_scope",
            f'delta_scope = "action" with delta_update = "{update}" never uses Eq. 3 (the '
            "threshold restarts from delta0 before its update is used); use delta_update = "
            '"input", or the "run" or "episode" scope',
        )
    return str(update), str(scope)


#: Most sensors a generator takes (each adds a predictor fit per action).
MAX_SENSORS = 256
#: Most predictor work per action, in ``window x history x (history + 1000)`` units summed
#: over the sensors (the kernel matrix of a fit, and the predictions of a 1,000-input
#: action): about 1 s on one core of this project's machines (measured in docs/contract.md).
MAX_WORK = 2e9


def check_work(owner: str, specs: Sequence[Any]) -> None:
    """Refuse sensors whose predictors would make one action cost more than about 1 s.

    Args:
        owner: Who checks (named in the message).
        specs: Sensor specs with ``name`` and ``predictor`` (``kind``, ``window``,
            ``history``).

    Raises:
        ConfigError: Naming the count, or the work and the costliest sensor.
    """
    if len(specs) > MAX_SENSORS:
        raise config_error(
            owner,
            "sensor",
            f"at most {MAX_SENSORS} sensors (each is refitted every action), got {len(specs)}",
        )
    costs = [
        (s.predictor.window * s.predictor.history * (s.predictor.history + 1000), s.name)
        for s in specs
        if s.predictor.kind != "last"
    ]
    total = sum(c for c, _ in costs)
    if total > MAX_WORK:
        worst = max(costs, key=lambda c: c[0])[1]  # the first of the costliest
        raise config_error(
            owner,
            "history",
            f"the predictors' work per action, sum of window x history x (history + 1000) = "
            f"{total:.3g}, exceeds {MAX_WORK:.0e} (about 1 s per action on one core); "
            f"reduce window or history (largest: sensor {worst!r}) or the number of sensors",
        )


# ---------------------------------------------------------------------- sensor readings
def check_name(owner: str, field: str, name: object) -> str:
    """A name that can be written anywhere (TOML, CSV headers, messages): printable text.

    Raises:
        ConfigError: If ``name`` is not a non-empty string of printable characters (no
            newline, tab or other control character), naming it and the first bad one.
    """
    if not isinstance(name, str) or not name.strip():
        raise config_error(owner, field, f"{field} must be a non-empty string, got {name!r}")
    for at, char in enumerate(name):
        if not char.isprintable():
            raise config_error(
                owner,
                field,
                f"{field} {name!r} must be printable text without control characters "
                f"(found {char!r} at position {at})",
            )
    return name


def check_sensor_names(owner: str, names: list[str]) -> tuple[str, ...]:
    """Sensor names, each a :func:`check_name` (they go into TOML, CSV and messages), none twice.

    Raises:
        ConfigError: Naming the ``sensors`` field and the bad or repeated names.
    """
    checked = tuple(check_name(owner, "sensors", name) for name in names)
    duplicated = sorted({n for n in checked if checked.count(n) > 1})
    if duplicated:
        raise config_error(owner, "sensors", f"sensor names must be unique, repeated: {duplicated}")
    return checked
