"""The ``Scene`` record: a triangle mesh in world z-up metres with its floor height."""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..io_utils import file_sha256


@dataclass(frozen=True, eq=False)
class Scene:
    """A scene as every later step sees it.

    vertices: float64 [N, 3], world frame, z up, metres.
    faces: int32 [M, 3], indices into ``vertices``; winding gives outward normals where known.
    floor_height: z of the walkable floor that the benchmark uses (m).
    scene_id: short stable name (file stem, or ``procedural-SEED``).
    source: the SCENE argument it was loaded from (a path or ``procedural:SEED``).
    sha256: hex digest of the source file(s); for procedural scenes, of the generated mesh bytes;
        when the loader added a ceiling, ``ceilings.ceiling_digest`` of that and the height.
    kind: ``procedural`` | ``mesh`` | ``rosmap``.
    source_files: the files read, in order (empty for procedural scenes).
    ceiling: height above the floor (m) of the ceiling the loader added (sos_bench.scenes.ceilings),
        None when it added none (the scene may still have its own, as procedural scenes do).
    source_sha256: ``sha256`` before any ceiling was added (the same when none was).
    """

    vertices: np.ndarray
    faces: np.ndarray
    floor_height: float
    scene_id: str
    source: str
    sha256: str
    kind: str
    source_files: tuple[str, ...] = field(default=())
    ceiling: float | None = None
    source_sha256: str = ""

    def __post_init__(self) -> None:
        v = np.ascontiguousarray(self.vertices, dtype=np.float64)
        f = np.ascontiguousarray(self.faces, dtype=np.int32)
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValueError(f"Scene.vertices must be [N, 3], got {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3:
            raise ValueError(f"Scene.faces must be [M, 3], got {f.shape}")
        v.setflags(write=False)
        f.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        object.__setattr__(self, "floor_height", float(self.floor_height))
        if not self.source_sha256:
            object.__setattr__(self, "source_sha256", self.sha256)

    @property
    def triangle_count(self) -> int:
        return int(self.faces.shape[0])

    @property
    def bounds(self) -> np.ndarray:
        """float64 [2, 3]: min and max corner."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    @property
    def triangles(self) -> np.ndarray:
        """float64 [M, 3, 3]: the corners of each face."""
        return self.vertices[self.faces]

    def mesh_sha256(self) -> str:
        """Digest of the mesh as loaded (vertices float64 little-endian, faces int32)."""
        return mesh_digest(self.vertices, self.faces)


def mesh_digest(vertices: np.ndarray, faces: np.ndarray) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(faces, dtype="<i4").tobytes())
    return h.hexdigest()


def files_digest(paths: Iterable[str | Path]) -> str:
    """sha256 over the bytes of the given files, in order (one file: that file's plain sha256)."""
    files = [Path(p) for p in paths]
    if len(files) == 1:
        return file_sha256(files[0])
    h = hashlib.sha256()
    for p in files:
        h.update(file_sha256(p).encode())
    return h.hexdigest()
