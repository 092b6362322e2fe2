"""The package's version: the one source is the package metadata (pyproject.toml).

A module of its own, so that modules deep in the package (``sgreward.sweep.run``) read the
version without importing the package root, a layer above them.
"""

from __future__ import annotations

import importlib.metadata

__all__ = ["__version__"]

try:
    __version__ = importlib.metadata.version("sgreward")
except importlib.metadata.PackageNotFoundError:  # pragma: no cover - run from a bare source tree
    __version__ = "0+unknown"
