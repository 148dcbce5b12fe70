"""Mesh files (.glb / .gltf / .obj / .ply) as a ``Scene`` in world z-up metres.

Rules (all decided from the geometry, never from the file type):

* Up axis (``detect_up_axis``): for each candidate up axis ('z' = the file is z-up, 'y' = the
  file is y-up as Habitat/Gibson/HM3D .glb scenes are), take the faces whose unit normal has
  ``normal . up > 0.95`` and bin them by height along that axis (0.05 m bins); the score is the
  largest area of three adjacent bins (one flat plane, wherever it falls against the bin edges).
  The floor of a building is its largest flat upward surface, while the walls that face one
  direction are smaller, so the axis with the larger score is up; ties go to 'z'.
  A y-up file is converted with (x, y, z) -> (x, -z, y), a +90 degree rotation about x (proper,
  so face winding and outward normals are kept).
* Units: after the up conversion the scene is rejected as centimetres when its vertical extent
  is over 20 m and its larger horizontal extent over 200 m (a 3 m storey over a 200 m plan is
  not a building in metres), or when any extent is over 1000 m.
* Floor height (``detect_floor_height``): the upward faces (``normal_z >= cos 45 deg``) are
  binned by centroid height in 0.05 m bins; bins are merged into clusters greedily, the bin of
  largest area first, each cluster being a peak bin and its non-empty unassigned neighbours
  (so a cluster spans at most 0.15 m and a floor that straddles a bin edge is one cluster).
  The floor is the lowest cluster whose area is ``>= max(1 m^2, 0.2 * largest cluster area)``;
  its height is the area-weighted mean centroid height of that cluster's faces. Downward faces
  (wall bottoms, slab undersides) never count.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote

import numpy as np
import numpy.typing as npt

from ..errors import SceneError, did_you_mean
from .scene import Scene, files_digest

__all__ = [
    "UP_AXES",
    "InvertedNormals",
    "check_units",
    "detect_floor_height",
    "detect_up_axis",
    "inverted_normals_reason",
    "load_mesh",
    "read_mesh_triangles",
    "y_up_to_z_up",
]

log = logging.getLogger(__name__)

MESH_SUFFIXES = (".glb", ".gltf", ".obj", ".ply")
UP_AXES = ("y", "z")

UP_NORMAL_MIN = 0.95  # detect_up_axis: a face is "horizontal upward" above this
UP_BIN = 0.05  # m, height bins of detect_up_axis
FLOOR_SLOPE_DEG = 45.0  # detect_floor_height: upward faces within this angle of +z
FLOOR_BIN = 0.05  # m
FLOOR_MIN_AREA = 1.0  # m^2
FLOOR_MIN_FRACTION = 0.2  # of the largest cluster's area

CM_VERTICAL = 20.0  # m
CM_HORIZONTAL = 200.0  # m
CM_ANY = 1000.0  # m


class NoFloorError(ValueError):
    """``detect_floor_height`` found no upward surface large enough to be a floor."""


# --------------------------------------------------------------------------- geometry helpers


def _face_normals_areas(
    vertices: np.ndarray, faces: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(cross, axis=1)
    area = 0.5 * norm
    with np.errstate(invalid="ignore", divide="ignore"):
        normals = cross / norm[:, None]
    normals[norm <= 0] = 0.0
    centroids = tri.mean(axis=1)
    return normals, area, centroids


def _bin_areas(
    heights: np.ndarray, areas: np.ndarray, size: float
) -> tuple[int, np.ndarray, np.ndarray]:
    """Histogram of areas by height: (first bin index, areas per bin, bin index of each face)."""
    idx = np.floor(heights / size).astype(np.int64)
    lo = int(idx.min())
    hist = np.bincount(idx - lo, weights=areas)
    return lo, hist, idx - lo


def y_up_to_z_up(vertices: npt.ArrayLike) -> np.ndarray:
    """(x, y, z) of a y-up file -> (x, -z, y) in the z-up world (+90 deg about x)."""
    v = np.asarray(vertices, dtype=np.float64)
    return np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)


def _plane_score(normals: np.ndarray, areas: np.ndarray, centroids: np.ndarray, axis: int) -> float:
    sel = (normals[:, axis] > UP_NORMAL_MIN) & (areas > 0)
    if not sel.any():
        return 0.0
    _, hist, _ = _bin_areas(centroids[sel, axis], areas[sel], UP_BIN)
    padded = np.concatenate([[0.0], hist, [0.0]])
    window = padded[:-2] + padded[1:-1] + padded[2:]
    return float(window.max())


def up_axis_scores(vertices: npt.ArrayLike, faces: npt.ArrayLike) -> dict[str, float]:
    """{'y': score, 'z': score}: area (m^2) of the largest horizontal upward plane per up axis."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return {"y": 0.0, "z": 0.0}
    normals, areas, centroids = _face_normals_areas(v, f)
    return {
        "y": _plane_score(normals, areas, centroids, 1),
        "z": _plane_score(normals, areas, centroids, 2),
    }


def detect_up_axis(vertices: npt.ArrayLike, faces: npt.ArrayLike) -> str:
    """'y' or 'z': the file axis along which the largest horizontal upward plane lies.

    Vertices are in the file's own frame. See the module docstring for the rule; ties
    (including a mesh with no upward face at all) give 'z'.
    """
    scores = up_axis_scores(vertices, faces)
    return "y" if scores["y"] > scores["z"] else "z"


def detect_floor_height(
    vertices: npt.ArrayLike, faces: npt.ArrayLike, *, max_slope_deg: float = FLOOR_SLOPE_DEG
) -> float:
    """z of the lowest large upward surface of a z-up mesh (see the module docstring).

    Raises ``NoFloorError`` (a ValueError) when no cluster of upward faces reaches the
    minimum area.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        raise NoFloorError("the mesh has no faces")
    normals, areas, centroids = _face_normals_areas(v, f)
    sel = (normals[:, 2] >= np.cos(np.radians(max_slope_deg))) & (areas > 0)
    if not sel.any():
        raise NoFloorError(f"no face points upwards (within {max_slope_deg:g} deg of +z)")
    z = centroids[sel, 2]
    a = areas[sel]
    _, hist, face_bin = _bin_areas(z, a, FLOOR_BIN)

    # greedy clusters: the largest unassigned bin with its non-empty unassigned neighbours
    label = np.full(hist.shape, -1, dtype=np.int64)
    nonempty = hist > 0
    cluster_areas: list[float] = []
    for i in np.argsort(-hist, kind="stable"):
        if not nonempty[i] or label[i] >= 0:
            continue
        members = [
            j for j in (i - 1, i, i + 1) if 0 <= j < len(hist) and nonempty[j] and label[j] < 0
        ]
        label[members] = len(cluster_areas)
        cluster_areas.append(float(hist[members].sum()))
    cluster_area = np.asarray(cluster_areas)
    largest = float(cluster_area.max())
    need = max(FLOOR_MIN_AREA, FLOOR_MIN_FRACTION * largest)
    ok = np.flatnonzero(cluster_area >= need)
    if len(ok) == 0:
        raise NoFloorError(
            f"the largest upward surface has {largest:.3g} m^2, less than {FLOOR_MIN_AREA:g} m^2"
        )
    face_cluster = label[face_bin]
    # lowest qualifying cluster: the one with the smallest bin index
    lowest_bin = {k: int(np.flatnonzero(label == k).min()) for k in ok}
    floor_cluster = min(ok, key=lambda c: lowest_bin[c])
    mine = face_cluster == floor_cluster
    return float(np.average(z[mine], weights=a[mine]))


def check_units(vertices: npt.ArrayLike) -> str | None:
    """None when the z-up extents look like metres, else the reason they look like centimetres."""
    ext = np.ptp(np.asarray(vertices, dtype=np.float64), axis=0)
    horizontal = float(max(ext[0], ext[1]))
    vertical = float(ext[2])
    text = f"extent {ext[0]:.4g} x {ext[1]:.4g} x {ext[2]:.4g} (x, y, z)"
    if vertical > CM_VERTICAL and horizontal > CM_HORIZONTAL:
        return (
            f"{text}: over {CM_VERTICAL:g} high and over {CM_HORIZONTAL:g} wide "
            "looks like centimetres; convert to metres (scale by 0.01)"
        )
    if float(ext.max()) > CM_ANY:
        return (
            f"{text}: an extent over {CM_ANY:g} looks like centimetres; convert to "
            "metres (scale by 0.01)"
        )
    return None


INVERTED_HINT = (
    "are its normals inverted (faces wound clockwise seen from outside)? flip them "
    "(trimesh: mesh.invert(); Blender: Mesh > Normals > Flip) and load it again"
)


@dataclass(frozen=True)
class InvertedNormals:
    """Evidence that a mesh's faces are wound inside out (``inverted_normals_reason``)."""

    reason: str
    certain: bool
    """True when closed parts show it (their volume is negative); False for open surfaces,
    where a floor facing down might also be a ceiling seen with the wrong up axis."""

    def hint(self, other_hint: str) -> str:
        """The hint of an error: the normals, and ``other_hint`` too unless certain."""
        normals = f"{self.reason}: {INVERTED_HINT}"
        return normals if self.certain else f"{other_hint}; or, {normals}"


def inverted_normals_reason(
    vertices: npt.ArrayLike, faces: npt.ArrayLike
) -> InvertedNormals | None:
    """Why the faces of a z-up mesh look wound inside out, or None. For the error paths only
    (a mesh without a floor or without a navigable cell): it costs a connectivity pass.

    The mesh's connected parts are of two kinds. Closed (watertight) parts: inverted when
    those of negative volume (faces wound inward) outweigh those of positive volume. Open
    surfaces: inverted when their lowest horizontal surface, the floor (the rule of
    ``detect_floor_height`` on the faces whose normal is within 45 deg of +z or of -z), has
    more of its area facing down than up. (A closed slab's underside faces down by right, so
    closed parts never count as floor.)
    """
    import trimesh

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return None
    merged = trimesh.Trimesh(vertices=v, faces=f, process=True)  # shared vertices joined
    inward = outward = 0.0
    open_parts: list[tuple[np.ndarray, np.ndarray]] = []
    for part in merged.split(only_watertight=False):
        if part.is_watertight:
            volume = float(part.volume)
            inward, outward = inward + max(-volume, 0.0), outward + max(volume, 0.0)
        else:
            open_parts.append((np.asarray(part.vertices), np.asarray(part.faces)))
    if inward > outward:
        return InvertedNormals(
            f"its closed parts wind inward (negative volume: {inward:.3g} m^3 "
            f"against {outward:.3g} m^3 wound outward)",
            certain=True,
        )
    if not open_parts:
        return None
    offsets = np.cumsum([0] + [len(pv) for pv, _ in open_parts[:-1]])
    v = np.concatenate([pv for pv, _ in open_parts])
    f = np.concatenate([pf + o for (_, pf), o in zip(open_parts, offsets, strict=True)])
    normals, areas, centroids = _face_normals_areas(v, f)
    flat = np.flatnonzero(
        (np.abs(normals[:, 2]) >= np.cos(np.radians(FLOOR_SLOPE_DEG))) & (areas > 0)
    )
    if len(flat) == 0:
        return None
    down = normals[flat, 2] < 0
    facing_up = f[flat].copy()
    facing_up[down] = facing_up[down][:, ::-1]
    try:
        floor = detect_floor_height(v, facing_up)
    except NoFloorError:
        return None
    near = np.abs(centroids[flat, 2] - floor) <= 1.5 * FLOOR_BIN
    up_area = float(areas[flat][near & ~down].sum())
    down_area = float(areas[flat][near & down].sum())
    if down_area > up_area:
        return InvertedNormals(
            f"the faces of its floor (z = {floor:.2f}) face down ({down_area:.3g} m^2 "
            f"against {up_area:.3g} m^2 facing up)",
            certain=False,
        )
    return None


# --------------------------------------------------------------------------- file reading


def _normalise_up(up: str | None, source: str) -> str | None:
    if up is None:
        return None
    text = str(up).strip().lower()
    norm = text.lstrip("+")
    for suffix in ("-up", "_up", "up"):
        if norm.endswith(suffix) and len(norm) > len(suffix):
            norm = norm[: -len(suffix)]
            break
    if norm in UP_AXES:
        return norm
    hint = did_you_mean(text, UP_AXES) or did_you_mean(norm, UP_AXES)
    if not hint:
        hint = " Did you mean 'y' (a y-up file, e.g. a Habitat .glb) or 'z' (z-up)?"
    raise SceneError(
        source,
        f"invalid up axis {up!r}: use 'y' or 'z', or leave it out to "
        "detect it from the geometry." + hint,
    )


def _gltf_buffer_files(path: Path) -> list[Path]:
    """External buffer files of a .gltf (data: URIs excluded)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return []
    out: list[Path] = []
    for buf in doc.get("buffers", []) if isinstance(doc, dict) else []:
        uri = buf.get("uri") if isinstance(buf, dict) else None
        if isinstance(uri, str) and not uri.startswith("data:"):
            p = path.parent / unquote(uri)
            if p.is_file():
                out.append(p)
    return out


def read_mesh_triangles(path: Path, source: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (float64, file frame) and faces (int64) of every triangle mesh in the file,
    with node transforms applied."""
    import trimesh

    try:
        loaded = trimesh.load(str(path), force="scene", process=False)
    except Exception as exc:  # trimesh raises many types on corrupt input
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        if isinstance(exc, FileNotFoundError):
            raise SceneError(
                source,
                f"cannot read the mesh file {path.name!r}: a file it "
                f"refers to is missing ({msg[:200]})",
            ) from None
        raise SceneError(
            source,
            f"cannot read the mesh file {path.name!r} "
            f"({type(exc).__name__}: {msg[:200]}); is it a valid "
            f"{path.suffix.lower()} file?",
        ) from None
    if not isinstance(loaded, trimesh.Scene):  # force="scene" always gives one
        raise SceneError(source, f"cannot read the mesh file {path.name!r} as a scene")
    verts: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    offset = 0
    try:
        nodes = loaded.graph.nodes_geometry
        for node in nodes:
            transform, name = loaded.graph[node]
            geom = loaded.geometry.get(name)
            if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
                continue
            v = np.asarray(geom.vertices, dtype=np.float64)
            t = np.asarray(transform, dtype=np.float64)
            if not np.allclose(t, np.eye(4)):
                v = v @ t[:3, :3].T + t[:3, 3]
            verts.append(v)
            faces.append(np.asarray(geom.faces, dtype=np.int64) + offset)
            offset += len(v)
    except Exception as exc:
        raise SceneError(
            source, f"cannot read the mesh file {path.name!r} ({type(exc).__name__}: {exc})"
        ) from None
    if not faces:
        raise SceneError(
            source,
            f"the mesh file {path.name!r} contains no triangles (empty, or only points/lines)",
        )
    return np.concatenate(verts), np.concatenate(faces)


def load_mesh(
    path: str | Path, *, up: str | None = None, floor_height: float | None = None
) -> Scene:
    """Load a mesh file as a z-up metric ``Scene`` (kind 'mesh').

    up: None (detect, see ``detect_up_axis``), 'y' (y-up file) or 'z' (z-up file).
    floor_height: the floor z in the z-up world; None detects it (``detect_floor_height``).
    Every unusable input raises ``SceneError`` naming the file.
    """
    path = Path(path)
    source = str(path)
    up_axis = _normalise_up(up, source)
    if not path.exists():
        raise SceneError(source, f"file not found: {path.name!r}")
    if not path.is_file():
        raise SceneError(source, f"{path.name!r} is not a file")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise SceneError(
            source,
            f"unsupported mesh type {path.suffix or '(none)'!r} for "
            f"{path.name!r}; use one of {', '.join(MESH_SUFFIXES)}",
        )

    vertices, faces = read_mesh_triangles(path, source)
    if not np.isfinite(vertices).all():
        raise SceneError(source, f"the mesh {path.name!r} has non-finite (NaN/inf) vertices")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise SceneError(source, f"the mesh {path.name!r} has face indices out of range")

    if up_axis is None:
        up_axis = detect_up_axis(vertices, faces)
        log.debug("%s: detected up axis %s", source, up_axis)
    if up_axis == "y":
        vertices = y_up_to_z_up(vertices)

    units = check_units(vertices)
    if units is not None:
        raise SceneError(source, f"{path.name!r}: {units}")

    if floor_height is None:
        try:
            floor = detect_floor_height(vertices, faces)
        except NoFloorError as exc:
            other = "y" if up_axis == "z" else "z"
            hint = f"Is the up axis wrong? try --up {other}, or give --floor-height"
            inverted = inverted_normals_reason(vertices, faces)
            raise SceneError(
                source,
                f"no floor found in {path.name!r} with up axis {up_axis!r}: {exc}. "
                + (hint if inverted is None else inverted.hint(hint)),
            ) from None
    else:
        try:
            floor = float(floor_height)
        except (TypeError, ValueError):
            raise SceneError(source, f"floor height {floor_height!r} is not a number") from None
        if not np.isfinite(floor):
            raise SceneError(source, f"floor height {floor_height!r} is not finite")

    files = [path]
    if path.suffix.lower() == ".gltf":
        files += _gltf_buffer_files(path)
    return Scene(
        vertices=vertices,
        faces=faces.astype(np.int32),
        floor_height=floor,
        scene_id=path.stem,
        source=source,
        sha256=files_digest(files),
        kind="mesh",
        source_files=tuple(str(p) for p in files),
    )
