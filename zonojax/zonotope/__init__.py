"""2-D zonotopes: the one set representation of zonojax (DESIGN §1)."""

from zonojax.zonotope._core import (
    DEGENERATE_LENGTH,
    Zonotope,
    area,
    contains,
    halfspaces,
    intersects,
    interval_hull,
    linear_map,
    margin,
    minkowski_sum,
    reduce_order,
    translate,
    vertices,
)

__all__ = [
    "DEGENERATE_LENGTH",
    "Zonotope",
    "area",
    "contains",
    "halfspaces",
    "intersects",
    "interval_hull",
    "linear_map",
    "margin",
    "minkowski_sum",
    "reduce_order",
    "translate",
    "vertices",
]
