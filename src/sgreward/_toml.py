"""The package's one TOML writer (tomli-w): every TOML file sgreward writes goes through it.

Values are written as tomli-w writes them, so whatever :mod:`tomllib` reads back is the
data given (strings with any printable or escaped character, floats including ``inf`` and
``nan``, nested tables and arrays of tables).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import tomli_w

__all__ = ["dumps"]


def dumps(data: Mapping[str, Any]) -> str:
    """``data`` as TOML text that :func:`tomllib.loads` reads back to an equal mapping."""
    return tomli_w.dumps(data)
