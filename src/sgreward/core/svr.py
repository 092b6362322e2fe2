"""Deprecated: the epsilon-SVR solver is :mod:`sgreward.core.svr_solver` (for one version)."""

from __future__ import annotations

import warnings

from sgreward.core.svr_solver import *  # noqa: F403
from sgreward.core.svr_solver import __all__  # noqa: F401

warnings.warn(
    "sgreward.core.svr is deprecated; import sgreward.core.svr_solver",
    DeprecationWarning,
    stacklevel=2,
)
