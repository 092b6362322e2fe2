"""Deprecated: the RBF kernel moved to :mod:`sgreward.core.rbf_kernel` (kept for one version)."""

from __future__ import annotations

import warnings

from sgreward.core.rbf_kernel import *  # noqa: F403
from sgreward.core.rbf_kernel import __all__  # noqa: F401

warnings.warn(
    "sgreward.core.rbf is deprecated; import sgreward.core.rbf_kernel",
    DeprecationWarning,
    stacklevel=2,
)
