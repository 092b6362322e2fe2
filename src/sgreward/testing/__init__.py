"""Testing aids: synthetic sensors (:mod:`sgreward.testing.synthetic`).

The reference engine moved to :mod:`sgreward.engines.reference`; its names are still
reachable here (deprecated, with a warning).
"""

from __future__ import annotations

import importlib
import warnings
from typing import Any

__all__: list[str] = []

_MOVED = ("ReferenceGenerator", "reference_logarithmic", "reference_weighted_average")


def __getattr__(name: str) -> Any:
    if name in _MOVED:
        warnings.warn(
            f"sgreward.testing.{name} is deprecated; import it from sgreward.engines.reference",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module("sgreward.engines.reference"), name)
    raise AttributeError(f"module 'sgreward.testing' has no attribute {name!r}")
