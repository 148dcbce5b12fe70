"""Analytic scenes made of axis-aligned boxes, with answers that can be computed by hand.

Used by the tests and useful to check a policy or a change in the spec: every box is a closed
solid with outward normals; the floor is a quad at z = 0 (normal +z).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import numpy.typing as npt

from .building_parts import Rect, combine, quad
from .building_parts import box_mesh as boxes_mesh
from .scene import Scene, mesh_digest

WALL_THICKNESS = 0.1


# the faces of one box in the order analytic scenes have always had (bottom, top, -y, +y, -x, +x):
# building_parts.box_mesh's rows reordered, so the analytic scenes keep their bytes
_FACE_ORDER = np.array([0, 1, 2, 3, 8, 9, 10, 11, 4, 5, 6, 7])


def box_mesh(lo: npt.ArrayLike, hi: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """A closed axis-aligned box [lo, hi] (3-vectors): 8 vertices, 12 outward triangles."""
    vertices, faces = boxes_mesh(lo, hi)
    return vertices, faces[_FACE_ORDER]


def floor_quad(
    lo_xy: tuple[float, float], hi_xy: tuple[float, float], z: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """An upward quad at height z over the rectangle [lo_xy, hi_xy]."""
    return quad(Rect(*lo_xy, *hi_xy).corners, z, facing_up=True)


def scene_from_boxes(
    name: str,
    floor_lo: tuple[float, float],
    floor_hi: tuple[float, float],
    boxes: Iterable[tuple[npt.ArrayLike, npt.ArrayLike]],
) -> Scene:
    """A scene of a floor quad over [floor_lo, floor_hi] and closed boxes, as (lo, hi) pairs."""
    v, f = combine([floor_quad(floor_lo, floor_hi), *(box_mesh(lo, hi) for lo, hi in boxes)])
    return Scene(
        v,
        f,
        floor_height=0.0,
        scene_id=name,
        source=f"analytic:{name}",
        sha256=mesh_digest(v, f),
        kind="analytic",
    )


def room_walls(
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    height: float = 2.5,
    t: float = WALL_THICKNESS,
) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """Four walls whose inner faces are the rectangle [x0, x1] x [y0, y1]."""
    return [
        ((x0 - t, y0 - t, 0), (x1 + t, y0, height)),
        ((x0 - t, y1, 0), (x1 + t, y1 + t, height)),
        ((x0 - t, y0, 0), (x0, y1, height)),
        ((x1, y0, 0), (x1 + t, y1, height)),
    ]


def empty_room(width: float = 4.0, depth: float = 3.0) -> Scene:
    """Inner free rectangle [0, width] x [0, depth], walls 2.5 m high and 0.1 m thick."""
    return scene_from_boxes(
        "empty-room", (-0.1, -0.1), (width + 0.1, depth + 0.1), room_walls(0, 0, width, depth)
    )


def single_wall_room(
    width: float = 6.0, depth: float = 4.0, wall_x: float = 3.0, wall_to: float = 3.0
) -> Scene:
    """A room with an inner wall along x = wall_x (0.1 m thick, centred) from y=0 to y=wall_to."""
    t = WALL_THICKNESS
    boxes = [
        *room_walls(0, 0, width, depth),
        ((wall_x - t / 2, 0, 0), (wall_x + t / 2, wall_to, 2.5)),
    ]
    return scene_from_boxes("single-wall", (-t, -t), (width + t, depth + t), boxes)


def table_and_shelf_room() -> Scene:
    """A 6 x 4 m room with a 0.75 m table at x in [1.5, 2.5] and a 2.0 m shelf at x in [3.5, 4.5]
    (both spanning y in [1.5, 2.5]): a camera at 1.25 m sees over the table, not over the shelf."""
    boxes = [
        *room_walls(0, 0, 6, 4),
        ((1.5, 1.5, 0), (2.5, 2.5, 0.75)),
        ((3.5, 1.5, 0), (4.5, 2.5, 2.0)),
    ]
    return scene_from_boxes("table-and-shelf", (-0.1, -0.1), (6.1, 4.1), boxes)
