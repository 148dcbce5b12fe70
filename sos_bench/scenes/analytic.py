"""Analytic scenes made of axis-aligned boxes, with answers that can be computed by hand.

Used by the tests and useful to check a policy or a change in the spec: every box is a closed
solid with outward normals; the floor is a quad at z = 0 (normal +z).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import numpy.typing as npt

from .scene import Scene, mesh_digest

WALL_THICKNESS = 0.1


def box_mesh(lo: npt.ArrayLike, hi: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """A closed axis-aligned box [lo, hi] (3-vectors): 8 vertices, 12 outward triangles."""
    a, b = np.asarray(lo, float), np.asarray(hi, float)
    corners = np.array(
        [[x, y, z] for z in (a[2], b[2]) for y in (a[1], b[1]) for x in (a[0], b[0])]
    )
    # corner index = x_bit + 2 * y_bit + 4 * z_bit
    faces = np.array(
        [
            [0, 2, 1],
            [1, 2, 3],  # bottom (-z)
            [4, 5, 6],
            [5, 7, 6],  # top (+z)
            [0, 1, 4],
            [1, 5, 4],  # y = lo (-y)
            [2, 6, 3],
            [3, 6, 7],  # y = hi (+y)
            [0, 4, 2],
            [2, 4, 6],  # x = lo (-x)
            [1, 3, 5],
            [3, 7, 5],  # x = hi (+x)
        ]
    )
    return corners, faces


def floor_quad(
    lo_xy: tuple[float, float], hi_xy: tuple[float, float], z: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    (x0, y0), (x1, y1) = lo_xy, hi_xy
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def combine(parts: Iterable[tuple[npt.ArrayLike, npt.ArrayLike]]) -> tuple[np.ndarray, np.ndarray]:
    vertices: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    offset = 0
    for v, f in parts:
        vertices.append(np.asarray(v, float))
        faces.append(np.asarray(f) + offset)
        offset += len(vertices[-1])
    return np.concatenate(vertices), np.concatenate(faces).astype(np.int32)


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


def l_corridor(length: float = 6.0, width: float = 1.2) -> Scene:
    """An L-shaped corridor: the union of [0, length] x [0, width] and [0, width] x [0, length]."""
    t = WALL_THICKNESS
    boxes = room_walls(0, 0, length, length)
    boxes.append(
        ((width, width, 0), (length, length, 2.5))
    )  # the solid block filling the L's inside
    return scene_from_boxes("l-corridor", (-t, -t), (length + t, length + t), boxes)


def table_and_shelf_room() -> Scene:
    """A 6 x 4 m room with a 0.75 m table at x in [1.5, 2.5] and a 2.0 m shelf at x in [3.5, 4.5]
    (both spanning y in [1.5, 2.5]): a camera at 1.25 m sees over the table, not over the shelf."""
    boxes = [
        *room_walls(0, 0, 6, 4),
        ((1.5, 1.5, 0), (2.5, 2.5, 0.75)),
        ((3.5, 1.5, 0), (4.5, 2.5, 2.0)),
    ]
    return scene_from_boxes("table-and-shelf", (-0.1, -0.1), (6.1, 4.1), boxes)
