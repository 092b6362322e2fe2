"""Validation helpers shared by the frozen config dataclasses.

Each raises :class:`~sgreward.errors.ConfigError` with a message of the form
``"<owner>: <field> must be > 0, got -1"``.
"""

from __future__ import annotations

import math

from sgreward.errors import ConfigError

__all__ = ["check_integer", "check_number", "config_error"]


def config_error(owner: str, field: str, detail: str) -> ConfigError:
    """A :class:`ConfigError` ``"<owner>: <detail>"`` that remembers field and detail."""
    return ConfigError(f"{owner}: {detail}", field=field, detail=detail)


def _fail(owner: str, field: str, condition: str, value: object) -> ConfigError:
    return config_error(owner, field, f"{field} must be {condition}, got {value!r}")


def check_number(
    owner: str,
    field: str,
    value: object,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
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

    Returns:
        The value as a float.

    Raises:
        ConfigError: If the value is not a number, not finite or out of bounds.
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(owner, field, "a number", value)
    if not math.isfinite(value):
        raise _fail(owner, field, "finite", value)
    if gt is not None and not value > gt:
        raise _fail(owner, field, f"> {gt:g}", value)
    if ge is not None and not value >= ge:
        raise _fail(owner, field, f">= {ge:g}", value)
    if lt is not None and not value < lt:
        raise _fail(owner, field, f"< {lt:g}", value)
    if le is not None and not value <= le:
        raise _fail(owner, field, f"<= {le:g}", value)
    return float(value)


def check_integer(owner: str, field: str, value: object, *, ge: int) -> int:
    """Check that ``value`` is an integer ``>= ge`` (booleans are refused).

    Raises:
        ConfigError: If the value is not an integer or is below ``ge``.
    """
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(owner, field, "an integer", value)
    if value < ge:
        raise _fail(owner, field, f">= {ge}", value)
    return value
