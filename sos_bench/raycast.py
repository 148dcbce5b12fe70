"""Embree ray casting over a scene mesh (embreex called directly: trimesh's wrappers are 2.5-3x
slower).

All queries are batched: origins and directions are float [N, 3]. Directions need not be unit
length; distances are then in units of the direction's length (Embree's ray parameter t).
embreex holds the GIL, so scale across processes, not threads.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .scenes.scene import Scene

MISS = np.inf


class RayCaster:
    """One Embree scene built from a triangle mesh (vertices [N, 3], faces [M, 3])."""

    def __init__(self, vertices: npt.ArrayLike, faces: npt.ArrayLike) -> None:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        self._scene = rtcore_scene.EmbreeScene()
        triangles = np.ascontiguousarray(vertices[faces], dtype=np.float32)
        if len(triangles) == 0:
            raise ValueError("cannot cast rays against an empty mesh")
        self._mesh = TriangleMesh(self._scene, triangles)
        self.triangle_count = len(triangles)

    @classmethod
    def from_scene(cls, scene: Scene) -> RayCaster:
        return cls(scene.vertices, scene.faces)

    @staticmethod
    def _rays(origins: npt.ArrayLike, directions: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        o = np.ascontiguousarray(np.asarray(origins, dtype=np.float32).reshape(-1, 3))
        d = np.ascontiguousarray(np.asarray(directions, dtype=np.float32).reshape(-1, 3))
        if o.shape != d.shape:
            raise ValueError(f"origins {o.shape} and directions {d.shape} differ")
        return o, d

    @staticmethod
    def _far(tfar: npt.ArrayLike, n: int) -> np.ndarray:
        return np.ascontiguousarray(np.broadcast_to(np.asarray(tfar, dtype=np.float32), (n,)))

    def distance(
        self, origins: npt.ArrayLike, directions: npt.ArrayLike, tfar: npt.ArrayLike | None = None
    ) -> np.ndarray:
        """float64 [N]: ray parameter t of the first hit, ``inf`` for a miss (or beyond tfar)."""
        o, d = self._rays(origins, directions)
        far = None if tfar is None else self._far(tfar, len(o))
        if len(o) == 0:
            return np.zeros(0)
        if far is None:
            t = self._scene.run(o, d, query="DISTANCE")
        else:
            t = self._scene.run(o, d, query="DISTANCE", dists=far.copy())
        t = t.astype(np.float64)
        t[t >= 1e36] = MISS
        if far is not None:
            t[t >= far] = MISS
        return t

    def depth_along(self, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """float32 [N]: Embree's raw ray parameter of the first hit (a huge value for a miss),
        for float32 [N, 3] rays; what the depth camera clips to max_depth."""
        return self._scene.run(origins, directions, query="DISTANCE")

    def occluded(
        self, origins: npt.ArrayLike, directions: npt.ArrayLike, tfar: npt.ArrayLike
    ) -> np.ndarray:
        """bool [N]: some geometry lies on the ray at parameter t in (0, tfar)."""
        o, d = self._rays(origins, directions)
        far = self._far(tfar, len(o))
        if len(o) == 0:
            return np.zeros(0, dtype=bool)
        hit = self._scene.run(o, d, query="OCCLUDED", dists=far.copy())
        return np.asarray(hit) != -1

    def first_hit(
        self, origins: npt.ArrayLike, directions: npt.ArrayLike, tfar: npt.ArrayLike | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(t [N] float64 with inf for a miss, geometric normal Ng [N, 3] float64 of the hit face).

        Ng follows the face winding: for counter-clockwise faces it points outward.
        """
        o, d = self._rays(origins, directions)
        far = None if tfar is None else self._far(tfar, len(o))
        if len(o) == 0:
            return np.zeros(0), np.zeros((0, 3))
        if far is None:
            out = self._scene.run(o, d, output=1)
        else:
            out = self._scene.run(o, d, output=1, dists=far.copy())
        t = out["tfar"].astype(np.float64)
        miss = out["geomID"] == -1
        t[miss] = MISS
        return t, out["Ng"].astype(np.float64)
