"""What the generated scenes share: plan rectangles, millimetre rounding, the wall between two
spaces, and meshes made of parts (quads, boxes) concatenated.

Used by the procedural generators (``procedural.py``: v1, ``procedural_v2/``: v2) and the
analytic test scenes (``analytic.py``). Nothing here draws a random number.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = [
    "EPS",
    "Rect",
    "box_mesh",
    "combine",
    "mm",
    "mm_mesh",
    "quad",
    "shared_wall",
]

EPS = 1e-6  # m: plan coordinates closer than this are equal


def mm(value: float) -> float:
    """``value`` rounded to 1 mm (a Python float)."""
    return round(float(value), 3)


@dataclass(frozen=True)
class Rect:
    """Axis-aligned rectangle [x0, x1] x [y0, y1] on the floor plane (m)."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def x_size(self) -> float:
        return self.x1 - self.x0

    @property
    def y_size(self) -> float:
        return self.y1 - self.y0

    @property
    def center(self) -> tuple[float, float]:
        return ((self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2)

    @property
    def corners(self) -> np.ndarray:
        """float64 [4, 2], counter-clockwise from (x0, y0)."""
        return np.array(
            [[self.x0, self.y0], [self.x1, self.y0], [self.x1, self.y1], [self.x0, self.y1]],
            dtype=np.float64,
        )

    def overlaps(self, other: Rect) -> bool:
        """The interiors intersect (touching edges do not count)."""
        return (
            min(self.x1, other.x1) - max(self.x0, other.x0) > EPS
            and min(self.y1, other.y1) - max(self.y0, other.y0) > EPS
        )

    def distance(self, other: Rect) -> float:
        dx = max(other.x0 - self.x1, self.x0 - other.x1, 0.0)
        dy = max(other.y0 - self.y1, self.y0 - other.y1, 0.0)
        return math.hypot(dx, dy)

    def grown(self, dx: float, dy: float) -> Rect:
        return Rect(self.x0 - dx, self.y0 - dy, self.x1 + dx, self.y1 + dy)

    def transposed(self) -> Rect:
        return Rect(self.y0, self.x0, self.y1, self.x1)


def shared_wall(a: Rect, b: Rect, thickness: float) -> Rect | None:
    """The stretch of wall that separates a and b, when they face each other across one wall
    ``thickness`` thick; None when they do not."""
    y_lo, y_hi = max(a.y0, b.y0), min(a.y1, b.y1)
    x_lo, x_hi = max(a.x0, b.x0), min(a.x1, b.x1)
    if y_hi - y_lo > EPS:
        for left, right in ((a, b), (b, a)):
            if abs(right.x0 - left.x1 - thickness) < EPS:
                return Rect(left.x1, y_lo, right.x0, y_hi)
    if x_hi - x_lo > EPS:
        for low, high in ((a, b), (b, a)):
            if abs(high.y0 - low.y1 - thickness) < EPS:
                return Rect(x_lo, low.y1, x_hi, high.y0)
    return None


# ---------------------------------------------------------------------------------------------
# Mesh parts: (vertices [N, 3], faces [M, 3] indexing them)


def quad(corners: npt.ArrayLike, z: float, facing_up: bool) -> tuple[np.ndarray, np.ndarray]:
    """A horizontal quad at height z over 4 counter-clockwise corners [4, 2]: 2 triangles,
    normal +z when ``facing_up`` (a floor), else -z (a ceiling)."""
    v = np.column_stack([np.asarray(corners, dtype=np.float64), np.full(4, z)])
    f = np.array([[0, 1, 2], [0, 2, 3]]) if facing_up else np.array([[0, 2, 1], [0, 3, 2]])
    return v, f


# Corner k of a box is (x1 if k & 1 else x0, y1 if k & 2 else y0, z1 if k & 4 else z0).
_BOX_FACES = np.array(
    [
        [0, 2, 1],
        [1, 2, 3],  # bottom, -z
        [4, 5, 6],
        [5, 7, 6],  # top, +z
        [0, 4, 2],
        [2, 4, 6],  # x0 side, -x
        [1, 3, 5],
        [3, 7, 5],  # x1 side, +x
        [0, 1, 4],
        [1, 5, 4],  # y0 side, -y
        [2, 6, 3],
        [3, 6, 7],  # y1 side, +y
    ],
    dtype=np.int64,
)
_CORNER_BITS = np.array([[k & 1, (k >> 1) & 1, (k >> 2) & 1] for k in range(8)], dtype=bool)


def box_mesh(lower: npt.ArrayLike, upper: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Closed axis-aligned boxes with outward normals: vertices float64 [K*8, 3] and faces
    int64 [K*12, 3] (bottom, top, -x, +x, -y, +y, two triangles each) for corners [K, 3]."""
    lo = np.asarray(lower, dtype=np.float64).reshape(-1, 3)
    hi = np.asarray(upper, dtype=np.float64).reshape(-1, 3)
    corners = np.where(_CORNER_BITS[None], hi[:, None, :], lo[:, None, :])
    faces = _BOX_FACES[None] + 8 * np.arange(len(lo))[:, None, None]
    return corners.reshape(-1, 3), faces.reshape(-1, 3)


def combine(parts: Iterable[tuple[npt.ArrayLike, npt.ArrayLike]]) -> tuple[np.ndarray, np.ndarray]:
    """One mesh of many parts, in their order: vertices float64 [N, 3], faces int32 [M, 3]
    (each part's faces shifted past the vertices before it)."""
    vertices: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    offset = 0
    for v, f in parts:
        vertices.append(np.asarray(v, dtype=np.float64))
        faces.append(np.asarray(f, dtype=np.int64) + offset)
        offset += len(vertices[-1])
    return np.concatenate(vertices), np.concatenate(faces).astype(np.int32)


def mm_mesh(parts: Iterable[tuple[npt.ArrayLike, npt.ArrayLike]]) -> tuple[np.ndarray, np.ndarray]:
    """``combine`` with the coordinates rounded to 1 mm (and -0.0 made 0.0), so that a
    generated mesh has the same bytes everywhere."""
    vertices, faces = combine(parts)
    return np.round(vertices, 3) + 0.0, faces
