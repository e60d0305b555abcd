"""Geometry layer: mean value coordinates, lasso -> cage, padding blend (no Qt)."""

from .cage_build import build_cage, select_points
from .cage_outline import CageError, cage_boundary, triangulate
from .mvc import mean_value_coordinates
from .padding import padding_weights, smoothstep

__all__ = [
    "CageError", "build_cage", "cage_boundary", "mean_value_coordinates", "padding_weights",
    "select_points", "smoothstep", "triangulate",
]
