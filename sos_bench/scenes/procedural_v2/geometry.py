"""Plan-frame polygons of the v2 generator: rectangles at an angle, circles as polygons,
rotations, and polygons as the mm-rounded tuples of a ``Solid``."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from ..building_parts import mm
from .records import CIRCLE_SIDES


def rect_polygon(cx: float, cy: float, sx: float, sy: float, yaw: float = 0.0) -> np.ndarray:
    """The corners [4, 2] (counter-clockwise) of an sx by sy rectangle centred at (cx, cy) and
    turned by yaw (rad)."""
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]]) / 2
    return local @ np.array([[c, s], [-s, c]]) + [cx, cy]


def circle_polygon(cx: float, cy: float, r: float, sides: int = CIRCLE_SIDES) -> np.ndarray:
    """A circle of radius r as a regular polygon [sides, 2], counter-clockwise."""
    a = np.arange(sides) * (2 * math.pi / sides)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def rotation(yaw: float) -> np.ndarray:
    """The 2 x 2 matrix turning column vectors by yaw (rad) counter-clockwise."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def as_tuple(polygon: npt.ArrayLike) -> tuple[tuple[float, float], ...]:
    """A polygon [K, 2] as the mm-rounded point tuples of a ``Solid``."""
    return tuple((mm(x), mm(y)) for x, y in np.asarray(polygon))
