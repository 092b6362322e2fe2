"""Deprecated: moved to :mod:`sgreward.testing.reference` (this alias will be removed)."""

import warnings

from sgreward.testing.reference import *  # noqa: F403
from sgreward.testing.reference import __all__  # noqa: F401

warnings.warn(
    "sgreward.reference is deprecated; import from sgreward.testing.reference instead",
    DeprecationWarning,
    stacklevel=2,
)
