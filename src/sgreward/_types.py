"""Array type aliases shared by the whole package (one definition of each)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["BoolArray", "FloatArray", "IntArray"]

FloatArray = NDArray[np.float64]
"""A float64 array."""
BoolArray = NDArray[np.bool_]
"""A boolean array."""
IntArray = NDArray[np.int64]
"""An int64 array."""
