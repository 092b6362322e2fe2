"""Testing aids: synthetic sensors (:mod:`sgreward.testing.synthetic`).

The reference engine is :mod:`sgreward.engines._reference`.
"""

from __future__ import annotations

__all__: list[str] = []
