"""Deprecated: moved to :mod:`sgreward.gym.reward` (this alias will be removed)."""

import warnings

from sgreward.gym.reward import *  # noqa: F403
from sgreward.gym.reward import __all__  # noqa: F401

warnings.warn(
    "sgreward.wrappers is deprecated; import from sgreward.gym.reward instead",
    DeprecationWarning,
    stacklevel=2,
)
