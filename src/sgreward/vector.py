"""Deprecated: moved to :mod:`sgreward.gym.vector` (this alias will be removed)."""

import warnings

from sgreward.gym.vector import *  # noqa: F403
from sgreward.gym.vector import __all__  # noqa: F401

warnings.warn(
    "sgreward.vector is deprecated; import from sgreward.gym.vector instead",
    DeprecationWarning,
    stacklevel=2,
)
