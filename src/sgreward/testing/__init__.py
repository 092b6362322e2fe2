"""Testing aids: the plain reference implementation the fast engine is held to."""

from sgreward.testing.reference import (
    ReferenceGenerator,
    reference_logarithmic,
    reference_weighted_average,
)

__all__ = ["ReferenceGenerator", "reference_logarithmic", "reference_weighted_average"]
