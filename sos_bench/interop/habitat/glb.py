"""The y-up ``.glb`` copy of a scene, with float32 vertices that rasterise to the scene's own grid.

glTF stores float32 vertices; our scenes are float64. Rounding each coordinate to the nearest
float32 moves it by up to half a float32 step (0.5 ulp: 1.9e-6 m at 30 m, 3.8e-6 m at 60 m),
which is harmless in the middle of a cell but not where the geometry lies *on* a cell edge, as
the walls of a ROS map do (their faces run along pixel edges, and a map with its origin on the
0.05 m lattice puts the pixel edges on the grid's cell edges). There the grid's strict overlap
test (``grid._rasterise_slab``: more than 1e-9 m) sees any outward move: a wall face that ends
at a cell corner and grows by 4e-7 m along its length overlaps the free cell beyond its end,
which becomes occupied, and the erosion by the agent radius then removes free cells around it
(aces lost 20 m2 of its 622 m2, intel 20 m2 of its 394 m2); and a bounding box that grows by
one float32 step across a cell edge gives the grid one more row or column.

``grid_safe_float32`` keeps nearest rounding (the float32 copy that our Embree ray caster
already works on, so rays see what they saw) except where it would carry geometry across a
cell edge, decided from the scene's own grid:

* only a coordinate of a vertex on a face that reaches into the slab the grid rasterises, and
  within one float32 step (+ 1e-9 m) of a cell edge, can be directed; every other one rounds
  to nearest (it cannot cross an edge, or nothing rasterises it);
* for such a vertex, each choice of directions (one sign per axis on an edge) points from the
  vertex into one of the cells around it; a choice is allowed when that cell is occupied in the
  scene's grid and the choice agrees with the vertex's vertical faces (towards the solid behind
  them, against their outward normals); among the allowed choices the one whose neighbour cells
  are occupied too is preferred (at a reflex corner: the cell opposite the free one);
* nearest rounding stays where it is harmless: it moves the coordinate the chosen way, or into
  an occupied cell when no face there runs across the move (a face end moving along its
  line), or (across the vertical faces there, when no face there runs along that
  axis: no face end moves) out of its wall by at most 5e-6 m, half the 1e-5 m that the
  rasteriser pushes a vertical face into its solid; otherwise the coordinate
  is rounded the chosen way, to its other float32 neighbour. In a map that is the end of a wall
  face at a convex corner: it is shortened by less than one float32 step instead of reaching
  into the free cell beyond;
* then the bounding box: the grid's origin and shape come from the scene's bounds
  (``grid.compute_grid``); where the rounded bounds would give another origin or shape, the
  extreme coordinates of vertices that lie on no vertical face (floor and ceiling corners) are
  rounded the other way, or else those of every vertex there into the scene (a wall face on the
  map's edge then moves into its wall).

Every coordinate is one of its two float32 neighbours (nothing moves by a float32 step);
positions in the dataset files are not touched. What the rounding cannot keep: a ray that
passes exactly through a wall corner that moved (cameras and targets both on cell centres make
such rays common) may be decided the other way by the ray caster, so a few cells of a candidate
set G can change (docs/habitat.md, "Round trip").
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...grid import Grid
from ...io_utils import atomic_write_bytes
from ...scenes import Scene
from ...spec import DEFAULT_SPEC, Spec
from .frames import z_up_to_habitat

__all__ = ["grid_frame", "grid_safe_float32", "write_y_up_glb"]

_MARGIN_CELLS = 2  # grid.compute_grid's margin around the scene's bounds
_EDGE_SLACK = 1e-9  # m: a coordinate this close to a cell edge (beyond one float32 step) is on it
_VERTICAL = 1e-9  # |n_z| / |n| below this: a vertical face
_AXIS = 1e-9  # |n_axis| / |n| above this: the face has a solid side along that axis
_ACROSS_SLACK = 5e-6  # m: half the push of grid._rasterise_slab (1e-5 m into a face's solid)


def grid_frame(bounds_xy: np.ndarray, res: float) -> tuple[np.ndarray, tuple[int, int]]:
    """(origin float64 [2], (height, width)) of the grid ``compute_grid`` lays over a scene
    whose x-y bounds are ``bounds_xy`` [[xmin, ymin], [xmax, ymax]] (its margin of 2 cells)."""
    lo, hi = np.asarray(bounds_xy[0], dtype=np.float64), np.asarray(bounds_xy[1], dtype=np.float64)
    origin = np.floor(lo / res) * res - _MARGIN_CELLS * res
    wh = np.ceil((hi - origin) / res).astype(int) + _MARGIN_CELLS
    return origin, (int(wh[1]), int(wh[0]))


def _neighbours(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(down, up): the float32 values (as float64) just below-or-at and just above-or-at."""
    nearest = values.astype(np.float32)
    down = np.where(
        nearest.astype(np.float64) > values, np.nextafter(nearest, np.float32(-np.inf)), nearest
    )
    up = np.where(
        nearest.astype(np.float64) < values, np.nextafter(nearest, np.float32(np.inf)), nearest
    )
    return down.astype(np.float64), up.astype(np.float64)


def _face_sides(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """int8 [N, 2]: per vertex and axis, +1 / -1 when its vertical faces all have their solid
    towards +axis / -axis (against the outward normal), 0 when none has or they disagree."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(n, axis=1)
    vertical = (length > 0) & (np.abs(n[:, 2]) <= _VERTICAL * length)
    sides = np.zeros((len(vertices), 2), dtype=np.int8)
    for axis in (0, 1):
        component = n[:, axis]
        towards = {
            +1: vertical & (component < -_AXIS * length),  # normal -axis: solid at +axis
            -1: vertical & (component > _AXIS * length),
        }
        seen = {}
        for sign, mask in towards.items():
            hit = np.zeros(len(vertices), dtype=bool)
            hit[faces[mask].ravel()] = True
            seen[sign] = hit
        sides[seen[+1] & ~seen[-1], axis] = 1
        sides[seen[-1] & ~seen[+1], axis] = -1
    return sides


def _slab_faces(vertices: np.ndarray, faces: np.ndarray, floor: float, spec: Spec) -> np.ndarray:
    """bool [M]: the face reaches into the slab the grid rasterises (floor + max_climb to
    floor + agent_height); the others only meet rays at cell centres."""
    z = vertices[faces, 2]
    return (z.max(axis=1) >= floor + spec.max_climb) & (z.min(axis=1) <= floor + spec.agent_height)


def _runs_along(vertices: np.ndarray, faces: np.ndarray, slab: np.ndarray) -> np.ndarray:
    """bool [N, 2]: per vertex and axis, a face of the slab at the vertex runs along that axis
    (any but a vertical face facing along it), so moving the vertex along it moves an end."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(n, axis=1)
    vertical = (length > 0) & (np.abs(n[:, 2]) <= _VERTICAL * length)
    out = np.zeros((len(vertices), 2), dtype=bool)
    for axis in (0, 1):
        facing = vertical & (np.abs(n[:, axis]) > _AXIS * length)
        out[faces[slab & ~facing].ravel(), axis] = True
    return out


def _occupied_at(grid: Grid, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    h, w = grid.shape
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    out = np.zeros(rows.shape, dtype=bool)
    out[inside] = grid.occupied[rows[inside], cols[inside]]
    return out


def grid_safe_float32(scene: Scene, grid: Grid, spec: Spec = DEFAULT_SPEC) -> np.ndarray:
    """float64 [N, 3]: the scene's vertices rounded to float32 values (see the module
    docstring) so that, stored as float32, they rasterise to ``grid``, the scene's own under
    ``spec``."""
    vertices = np.asarray(scene.vertices, dtype=np.float64)
    faces = np.asarray(scene.faces)
    res = grid.resolution
    out = vertices.astype(np.float32).astype(np.float64)  # z (and default x, y): nearest
    xy = vertices[:, :2]
    down, up = _neighbours(xy)
    # per axis: the index of the nearest cell edge, and whether the value is on it
    u = (xy - grid.origin[None, :]) / res
    edge = np.rint(u).astype(np.int64)
    line = grid.origin[None, :] + edge * res
    step = up - down
    near = np.abs(xy - line) <= step + _EDGE_SLACK
    slab = _slab_faces(vertices, faces, grid.floor_height, spec)
    in_slab = np.zeros(len(vertices), dtype=bool)
    in_slab[faces[slab].ravel()] = True
    near &= in_slab[:, None]
    sides = _face_sides(vertices, faces)
    cell = np.floor(u).astype(np.int64)  # the cell of an axis that is not on an edge

    best_score = np.zeros(len(xy), dtype=np.int64)
    best = np.zeros((len(xy), 2), dtype=np.int8)
    tied = np.zeros((len(xy), 2), dtype=bool)  # an equally good choice with the other sign

    def index(axis: int, sign: np.ndarray) -> np.ndarray:
        return np.where(near[:, axis], edge[:, axis] + np.minimum(sign, 0), cell[:, axis])

    choices = [(sx, sy) for sx in (-1, 1) for sy in (-1, 1)]
    for sx, sy in choices:
        s = np.array([sx, sy], dtype=np.int8)
        signs = np.where(near, s[None, :], 0).astype(np.int64)
        col, row = index(0, signs[:, 0]), index(1, signs[:, 1])
        allowed = _occupied_at(grid, row, col)
        allowed &= np.all((sides == 0) | ~near | (sides == s[None, :]), axis=1)
        side_x = _occupied_at(grid, index(1, -signs[:, 1]), col)
        side_y = _occupied_at(grid, row, index(0, -signs[:, 0]))
        score = np.where(allowed, 1 + side_x.astype(np.int64) + side_y, 0)
        better = score > best_score
        same = (score == best_score) & (score > 0)
        tied[same] |= best[same] != s[None, :]
        tied[better] = False
        best[better] = s
        best_score = np.maximum(best_score, score)
    directed = near & (best_score[:, None] > 0) & ~tied
    # nearest rounding is kept wherever it is harmless: on the chosen side, into an occupied
    # cell, or (across a vertical face) out of its wall by less than half the grid's push back
    nearest = out[:, :2]
    towards = np.sign(nearest - xy).astype(np.int64)
    signs = np.where(directed, best, 0).astype(np.int64)
    harmless = (towards == 0) | (towards == signs)
    runs = _runs_along(vertices, faces, slab)
    # into an occupied cell: only where no face at the vertex runs across the move (it would
    # sweep along its whole length, through other cells)
    into_x = _occupied_at(grid, index(1, signs[:, 1]), index(0, towards[:, 0]))
    into_y = _occupied_at(grid, index(1, towards[:, 1]), index(0, signs[:, 0]))
    harmless[:, 0] |= into_x & ~runs[:, 1]
    harmless[:, 1] |= into_y & ~runs[:, 0]
    harmless |= (sides != 0) & ~runs & (np.abs(nearest - xy) <= _ACROSS_SLACK)
    chosen = np.where(best > 0, up, down)
    out[:, :2] = np.where(directed & ~harmless, chosen, nearest)
    _keep_frame(out, vertices, down, up, sides, grid)
    return out


def _keep_frame(
    out: np.ndarray,
    vertices: np.ndarray,
    down: np.ndarray,
    up: np.ndarray,
    sides: np.ndarray,
    grid: Grid,
) -> None:
    """Round the extreme coordinates (in place) the other way where the rounded bounds would
    give the grid another origin or shape: of vertices on no vertical face, else of all."""
    free_vertex = ~np.any(sides != 0, axis=1)

    def frame_kept(axis: int, size_too: bool) -> bool:
        bounds = np.stack([out[:, :2].min(axis=0), out[:, :2].max(axis=0)])
        origin, shape = grid_frame(bounds, grid.resolution)
        same_size = shape[1 - axis] == grid.shape[1 - axis]
        return bool(origin[axis] == grid.origin[axis]) and (same_size or not size_too)

    for axis in (0, 1):
        column = vertices[:, axis]
        for extreme, size_too, inward in ((column.min(), False, up), (column.max(), True, down)):
            if frame_kept(axis, size_too):
                continue
            at = column == extreme
            # floor and ceiling corners either way, else every vertex there into the scene
            # (a wall face on the edge then moves into its wall, which is always harmless)
            for movable, option in ((at & free_vertex, down), (at & free_vertex, up), (at, inward)):
                kept = out[movable, axis].copy()
                out[movable, axis] = option[movable, axis]
                if frame_kept(axis, size_too):
                    break
                out[movable, axis] = kept


def write_y_up_glb(
    scene: Scene, path: Path, grid: Grid | None = None, spec: Spec = DEFAULT_SPEC
) -> None:
    """Write the scene as a y-up binary glTF (triangles only) to ``path``, atomically; with
    ``grid`` (the scene's own under ``spec``), its vertices rounded by ``grid_safe_float32``,
    else to nearest."""
    import trimesh

    vertices = scene.vertices if grid is None else grid_safe_float32(scene, grid, spec)
    mesh = trimesh.Trimesh(vertices=z_up_to_habitat(vertices), faces=scene.faces, process=False)
    data = mesh.export(file_type="glb")
    if not isinstance(data, bytes):  # trimesh's export returns bytes for binary formats
        raise TypeError(f"trimesh exported a glb as {type(data).__name__}, not bytes")
    atomic_write_bytes(path, data)
