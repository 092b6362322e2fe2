"""Deprecated: the epsilon-SVR fit is :mod:`sgreward.core.svr_estimator` (for one version)."""

from __future__ import annotations

import warnings

from sgreward.core.svr_estimator import *  # noqa: F403
from sgreward.core.svr_estimator import __all__  # noqa: F401

warnings.warn(
    "sgreward.core.svr_fit is deprecated; import sgreward.core.svr_estimator",
    DeprecationWarning,
    stacklevel=2,
)
