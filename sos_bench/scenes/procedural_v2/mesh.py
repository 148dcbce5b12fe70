"""The mesh of a v2 plan and its ``Scene``: floor and ceiling quads and one closed prism per
solid, or the ROS-map extrusion of a SLAM plan's map; coordinates rounded to 1 mm."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..building_parts import mm_mesh, quad
from ..scene import Scene, mesh_digest
from .plan import procedural_v2_plan
from .records import PLAN_RESOLUTION, SLAM_MARGIN, PlanV2


def prism_mesh(polygon: np.ndarray, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed prism over a convex counter-clockwise polygon [K, 2], outward normals."""
    p = np.asarray(polygon, dtype=np.float64)
    k = len(p)
    vertices = np.concatenate(
        [np.column_stack([p, np.full(k, z0)]), np.column_stack([p, np.full(k, z1)])]
    )
    i = np.arange(1, k - 1)
    bottom = np.column_stack([np.zeros(k - 2, int), i + 1, i])
    top = np.column_stack([np.full(k - 2, k), k + i, k + i + 1])
    a = np.arange(k)
    b = (a + 1) % k
    sides = np.concatenate([np.column_stack([a, b, k + b]), np.column_stack([a, k + b, k + a])])
    return vertices, np.concatenate([bottom, top, sides])


def plan_mesh(plan: PlanV2) -> tuple[np.ndarray, np.ndarray]:
    """Vertices float64 [N, 3] (world frame, rounded to mm) and faces int32 [M, 3]."""
    parts: list[tuple[np.ndarray, np.ndarray]] = []
    if plan.state is not None:
        from ..rosmaps import occupancy_mesh

        m = SLAM_MARGIN
        image = plan.state[::-1]  # image row 0 is the top of the map
        v, f = occupancy_mesh(
            image, PLAN_RESOLUTION, lambda xy: plan.to_world(xy - m), plan.wall_height
        )
        parts.append((v, f))
        h, w = image.shape
        corners = plan.to_world(np.array([[0, 0], [w, 0], [w, h], [0, h]]) * PLAN_RESOLUTION - m)
        parts.append(quad(corners, plan.ceiling_height, facing_up=False))
    else:
        sx, sy = plan.size
        corners = plan.to_world(np.array([[0, 0], [sx, 0], [sx, sy], [0, sy]], dtype=np.float64))
        parts.append(quad(corners, 0.0, facing_up=True))
        parts.append(quad(corners, plan.ceiling_height, facing_up=False))
        for s in plan.solids:
            v, f = prism_mesh(plan.to_world(np.array(s.polygon)), s.z0, s.z1)
            parts.append((v, f))
    return mm_mesh(parts)


@lru_cache(maxsize=32)
def procedural_v2_scene(seed: int) -> Scene:
    """Building ``seed`` of generator v2 as a Scene (floor at z = 0, with its ceiling)."""
    vertices, faces = plan_mesh(procedural_v2_plan(seed))
    return Scene(
        vertices,
        faces,
        floor_height=0.0,
        scene_id=f"procedural-v2-{seed}",
        source=f"procedural-v2:{seed}",
        sha256=mesh_digest(vertices, faces),
        kind="procedural",
        source_files=(),
    )
