"""Deprecated: moved to :mod:`sgreward.engines.reference` (this alias will be removed)."""

import warnings

from sgreward.engines.reference import *  # noqa: F403
from sgreward.engines.reference import __all__  # noqa: F401

warnings.warn(
    "sgreward.reference is deprecated; import from sgreward.engines.reference instead",
    DeprecationWarning,
    stacklevel=2,
)
