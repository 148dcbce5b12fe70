"""Occupancy grid and navigable free space of a scene (spec v1, docs/spec.md "Occupancy").

Cell [i, j] (row i, column j) covers x in [origin[0] + j*res, origin[0] + (j+1)*res) and
y in [origin[1] + i*res, origin[1] + (i+1)*res); its centre is
(origin[0] + (j + 0.5) * res, origin[1] + (i + 0.5) * res). Row 0 is the smallest y.
"""

from __future__ import annotations

import contextlib
import functools
import io
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .errors import SceneError, SosBenchError
from .io_utils import atomic_write_bytes
from .raycast import RayCaster
from .scenes.scene import Scene
from .spec import DEFAULT_SPEC, Spec


@dataclass(frozen=True, eq=False)
class Grid:
    """free: bool [H, W], navigable after erosion by the agent radius.
    occupied: bool [H, W], obstacle cells (geometry in the body slab) before erosion.
    floor: bool [H, W], a floor surface lies beneath the cell.
    resolution: cell side (m). origin: float64 [2], world x, y of the outer corner of cell [0, 0].
    floor_height: z of the floor the grid was cut at (m).

    The arrays are stored as read-only copies, so the arrays derived from them (``islands``,
    ``blocked_padded``, ``reflex_corners``: cached properties, computed on first use) never go
    stale: a grid is the one per-grid cache of the free-space test, the simulator and the path
    search.
    """

    free: np.ndarray
    occupied: np.ndarray
    floor: np.ndarray
    resolution: float
    origin: np.ndarray
    floor_height: float

    def __post_init__(self) -> None:
        for name in ("free", "occupied", "floor"):
            array = np.array(getattr(self, name), dtype=bool)
            if array.ndim != 2:
                raise ValueError(f"grid.{name} must be a 2D boolean array, got shape {array.shape}")
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        if self.occupied.shape != self.free.shape or self.floor.shape != self.free.shape:
            raise ValueError(
                f"grid arrays differ in shape: free {self.free.shape}, occupied "
                f"{self.occupied.shape}, floor {self.floor.shape}"
            )
        origin = np.array(self.origin, dtype=np.float64).reshape(2)
        origin.setflags(write=False)
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "resolution", float(self.resolution))
        object.__setattr__(self, "floor_height", float(self.floor_height))

    def __reduce__(self) -> tuple[type[Grid], tuple[Any, ...]]:
        # rebuilt through __init__ (read-only copies; derived arrays recomputed when asked)
        return (
            Grid,
            (self.free, self.occupied, self.floor, self.resolution, self.origin, self.floor_height),
        )

    @functools.cached_property
    def islands(self) -> np.ndarray:
        """int32 [H, W]: connected components of ``free`` (4-connected), labelled 1..K by
        decreasing area (ties by first cell in row-major order); 0 where not free."""
        labels = label_islands(self.free)
        labels.setflags(write=False)
        return labels

    @functools.cached_property
    def blocked_padded(self) -> np.ndarray:
        """bool [H + 2, W + 2]: not free, padded by one ring of blocked cells (the outside of
        the grid counts as blocked); cell [i, j] is at [i + 1, j + 1]."""
        padded = np.pad(~self.free, 1, constant_values=True)
        padded.setflags(write=False)
        return padded

    @functools.cached_property
    def reflex_corners(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The reflex corners of the free region: lattice points where exactly one of the four
        cells around is blocked. (rows, cols, sx, sy): int64 [N] lattice coordinates (the point
        (x = col, y = row) in cell units, in row-major order) and float64 [N] signs (+1 / -1)
        of the direction from the corner into the free cell diagonal to the blocked one."""
        b = self.blocked_padded
        # lattice point (r, c), r in 0..H, c in 0..W, sits at cell units (x=c, y=r); around it
        # the cells (r-1, c-1) LL, (r-1, c) LR, (r, c-1) UL, (r, c) UR, i.e. b[r, c], b[r, c+1]..
        ll, lr, ul, ur = b[:-1, :-1], b[:-1, 1:], b[1:, :-1], b[1:, 1:]
        count = ll.astype(np.int8) + lr + ul + ur
        rr, cc = np.nonzero(count == 1)
        sx = np.where(ll[rr, cc] | ul[rr, cc], 1.0, -1.0)  # blocked on the left -> go right
        sy = np.where(ll[rr, cc] | lr[rr, cc], 1.0, -1.0)  # blocked below -> go up
        for array in (rr, cc, sx, sy):
            array.setflags(write=False)
        return rr, cc, sx, sy

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.free.shape)

    @property
    def island_count(self) -> int:
        return int(self.islands.max()) if self.islands.size else 0

    def island_areas(self) -> np.ndarray:
        """float64 [K]: area (m^2) of islands 1..K."""
        counts = np.bincount(self.islands.ravel(), minlength=self.island_count + 1)[1:]
        return counts * self.resolution**2

    def cell_centers(self, rows: npt.ArrayLike, cols: npt.ArrayLike) -> np.ndarray:
        """float64 [N, 2]: world x, y of the centres of cells (rows[k], cols[k])."""
        rows = np.asarray(rows)
        cols = np.asarray(cols)
        x = self.origin[0] + (cols + 0.5) * self.resolution
        y = self.origin[1] + (rows + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def world_to_cell(self, xy: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Row and column (int64) of the cells containing world points xy [..., 2] (unclipped)."""
        xy = np.asarray(xy, dtype=np.float64)
        cols = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        rows = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return rows, cols

    def is_free(self, xy: npt.ArrayLike) -> np.ndarray:
        """bool [...]: the points lie in navigable cells (False outside the grid)."""
        rows, cols = self.world_to_cell(xy)
        h, w = self.shape
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        out = np.zeros(rows.shape, dtype=bool)
        out[inside] = self.free[rows[inside], cols[inside]]
        return out

    @property
    def extent(self) -> np.ndarray:
        """float64 [2, 2]: [[xmin, ymin], [xmax, ymax]] of the grid."""
        h, w = self.shape
        lo = np.asarray(self.origin, dtype=np.float64)
        return np.stack([lo, lo + np.array([w, h]) * self.resolution])

    def save_npz(self, path: str | Path) -> None:
        """Write exactly free, occupied, resolution, origin (the documented grid file),
        atomically."""
        buf = io.BytesIO()
        np.savez_compressed(
            buf,
            free=self.free.astype(bool),
            occupied=self.occupied.astype(bool),
            resolution=np.float64(self.resolution),
            origin=np.asarray(self.origin, dtype=np.float64),
        )
        atomic_write_bytes(path, buf.getvalue())


# --------------------------------------------------------------------------------------------
# Computing the grid of a scene
# --------------------------------------------------------------------------------------------

DEFAULT_MAX_CELLS = 25_000_000
"""The most cells a grid may have (5000 x 5000: 250 m x 250 m at 5 cm) unless raised with
``--max-cells`` / ``$SOS_BENCH_MAX_CELLS``: a bigger grid is refused before anything is
allocated (a map in the wrong units would otherwise ask for gigabytes)."""

MAX_CELLS_ENV = "SOS_BENCH_MAX_CELLS"


def max_grid_cells() -> int:
    """The cell limit of this process: ``$SOS_BENCH_MAX_CELLS`` when set, else the default."""
    text = os.environ.get(MAX_CELLS_ENV)
    if not text:
        return DEFAULT_MAX_CELLS
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise SosBenchError(f"${MAX_CELLS_ENV}={text!r}: expected a whole number of cells >= 1")
    return value


_MARGIN_CELLS = 2
_NORMAL_OFFSET = 1e-5  # m: vertical faces are rasterised this far inside their solid
_BISECT_EDGE = 0.25  # m: projected triangles are split until no edge is longer
_SAT_EPS = 1e-9  # m: strict overlap (touching a cell's border is not overlapping it)


def grid_frame(scene: Scene, spec: Spec | None = None) -> tuple[np.ndarray, tuple[int, int]]:
    """(origin [2], (height, width)) of the grid of ``scene`` under ``spec``: its x-y bounds
    with a margin of ``_MARGIN_CELLS``, from the bounds alone. A grid over the cell limit
    (``max_grid_cells``) is refused here (SceneError with the hint), so every step that costs
    memory in proportion to the scene's area (the ceiling test of a mesh, the rasterisation)
    can call it first."""
    spec = spec or DEFAULT_SPEC
    res = float(spec.grid_resolution)
    lo, hi = scene.bounds[0, :2], scene.bounds[1, :2]
    origin = np.floor(lo / res) * res - _MARGIN_CELLS * res
    shape_wh = np.ceil((hi - origin) / res).astype(int) + _MARGIN_CELLS
    width, height = int(shape_wh[0]), int(shape_wh[1])
    limit = max_grid_cells()
    if width * height > limit:
        extent = hi - lo
        raise SceneError(
            scene.source,
            f"its grid would have {height} x {width} = "
            f"{width * height:,} cells ({extent[0]:.0f} m x {extent[1]:.0f} m at "
            f"{res} m), more than the limit of {limit:,}; check the scene's units "
            "(a map's resolution is in m per pixel), or raise the limit with "
            f"--max-cells N (or ${MAX_CELLS_ENV})",
        )
    return origin, (height, width)


GRID_PROGRESS_CELLS = 4_000_000
"""Grids of at least this many cells (100 m x 100 m at 5 cm: tens of seconds) show a progress
bar while they are computed, on a terminal (``compute_grid``'s ``progress``)."""

QUIET_ENV = "SOS_BENCH_QUIET"
"""Set (to anything but '' or '0') by the commands' ``--quiet``: no grid progress bar, in the
command's process or its local workers (they inherit it)."""


@contextlib.contextmanager
def quiet_grids(quiet: bool = True) -> Iterator[None]:
    """Within the block (``quiet``), no grid shows a progress bar, in this process or in the
    local workers started meanwhile (``$SOS_BENCH_QUIET``, restored after)."""
    if not quiet:
        yield
        return
    previous = os.environ.get(QUIET_ENV)
    os.environ[QUIET_ENV] = "1"
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop(QUIET_ENV, None)
        else:
            os.environ[QUIET_ENV] = previous


_RAY_BLOCK = 1_000_000  # cells whose rays are cast together (the unit of the progress bar)
_TRIANGLE_BLOCK = 20_000  # triangles rasterised together


def _grid_progress(scene: Scene, cells: int, blocks: int, progress: bool | None) -> Any:
    """The tqdm bar of one grid's computation (stderr, removed when done). ``progress``: True
    or False; None: only for a grid of at least GRID_PROGRESS_CELLS cells, when stderr is a
    terminal, $SOS_BENCH_QUIET is not set and this is no worker process (the bars of workers
    would overwrite their command's own)."""
    import multiprocessing

    from tqdm import tqdm

    disable: bool | None = not progress  # tqdm: None disables it when stderr is no terminal
    if progress is None:
        quiet = os.environ.get(QUIET_ENV, "") not in ("", "0")
        worker = multiprocessing.parent_process() is not None
        disable = True if cells < GRID_PROGRESS_CELLS or quiet or worker else None
    return tqdm(
        total=blocks, desc=f"grid of {scene.scene_id}", unit="block", leave=False, disable=disable
    )


def compute_grid(scene: Scene, spec: Spec | None = None, *, progress: bool | None = None) -> Grid:
    """The occupancy grid and navigable free space of ``scene`` under ``spec`` (docs/spec.md).

    occupied: some part of a triangle between floor + max_climb and floor + agent_height
        overlaps the cell (positive area; for vertical faces, just inside their solid), or the
        cell centre at floor + max_climb lies inside a closed solid (an upward ray from there
        first meets a back face).
    floor: a downward ray from the cell centre at floor + max_climb first meets, within
        2 * max_climb, a front face whose normal is within max_slope_deg of up.
    free: floor and not occupied, and the distance from the cell centre to the centre of every
        blocked cell (occupied or without floor) is > agent_radius (Euclidean distance transform).
    """
    from scipy import ndimage

    spec = spec or DEFAULT_SPEC
    res = float(spec.grid_resolution)
    floor_z = float(scene.floor_height)
    origin, (height, width) = grid_frame(scene, spec)

    rows_per_block = max(1, _RAY_BLOCK // max(width, 1))
    ray_blocks = range(0, height, rows_per_block)
    with _grid_progress(scene, height * width, len(ray_blocks), progress) as bar:
        occupied = _rasterise_slab(
            scene.triangles,
            floor_z + spec.max_climb,
            floor_z + spec.agent_height,
            origin,
            res,
            (height, width),
            on_block=lambda blocks: _extend(bar, blocks + len(ray_blocks)),
        )
        caster = RayCaster.from_scene(scene)
        floor = np.zeros((height, width), dtype=bool)
        for r0 in ray_blocks:  # every ray is cast alone: the blocks change no cell
            r1 = min(r0 + rows_per_block, height)
            inside, floor[r0:r1] = _cast_floor_rays(caster, scene, spec, origin, r0, r1, width)
            occupied[r0:r1] |= inside
            bar.update(1)

    blocked = occupied | ~floor
    clearance = ndimage.distance_transform_edt(~blocked) * res
    free = ~blocked & (clearance > spec.agent_radius + 1e-9)
    return Grid(
        free=free,
        occupied=occupied,
        floor=floor,
        resolution=res,
        origin=origin.astype(np.float64),
        floor_height=floor_z,
    )


def _extend(bar: Any, total: int) -> None:
    """One block done; the bar's length is known once the rasterisation has split its
    triangles (its blocks, then the ray blocks)."""
    if bar.total != total:
        bar.total = total
        bar.refresh()
    bar.update(1)


def _cast_floor_rays(
    caster: RayCaster,
    scene: Scene,
    spec: Spec,
    origin: np.ndarray,
    r0: int,
    r1: int,
    width: int,
) -> tuple[np.ndarray, np.ndarray]:
    """(inside, floor), bool [r1 - r0, W], of the grid rows r0 to r1 (``compute_grid``): from
    each cell centre at floor + max_climb, the upward ray first meets a back face (inside a
    solid), and the downward ray meets an upward face within 2 max_climb (floor)."""
    res = float(spec.grid_resolution)
    floor_z = float(scene.floor_height)
    rows, cols = np.mgrid[r0:r1, 0:width]
    xy = np.stack(
        [origin[0] + (cols.ravel() + 0.5) * res, origin[1] + (rows.ravel() + 0.5) * res], axis=1
    )
    start = np.column_stack([xy, np.full(len(xy), floor_z + spec.max_climb)])

    t_up, n_up = caster.first_hit(start, np.tile([0.0, 0.0, 1.0], (len(xy), 1)))
    inside = np.isfinite(t_up) & (n_up[:, 2] > 0)

    t_dn, n_dn = caster.first_hit(
        start, np.tile([0.0, 0.0, -1.0], (len(xy), 1)), tfar=2.0 * spec.max_climb
    )
    cos_slope = np.cos(np.radians(spec.max_slope_deg))
    n_len = np.linalg.norm(n_dn, axis=1)
    up_facing = n_dn[:, 2] >= cos_slope * np.maximum(n_len, 1e-30)
    floor = np.isfinite(t_dn) & up_facing
    return inside.reshape(r1 - r0, width), floor.reshape(r1 - r0, width)


def label_islands(free: np.ndarray) -> np.ndarray:
    """4-connected components of ``free``, labelled 1..K by decreasing area (ties: first cell)."""
    from scipy import ndimage

    labels, count = ndimage.label(free)
    if count == 0:
        return labels.astype(np.int32)
    sizes = np.bincount(labels.ravel(), minlength=count + 1)[1:]
    first = ndimage.minimum(
        np.arange(labels.size).reshape(labels.shape), labels, index=np.arange(1, count + 1)
    )
    order = np.lexsort((np.asarray(first), -sizes))  # by size desc, then first cell
    remap = np.zeros(count + 1, dtype=np.int32)
    remap[order + 1] = np.arange(1, count + 1, dtype=np.int32)
    return remap[labels]


def _clip_below(
    tris: np.ndarray, keep: np.ndarray, z: float, keep_above: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Clip triangles [M, 3, 3] to the half-space z >= z (keep_above) or z <= z.

    Returns (triangles [K, 3, 3], parent index [K]); quads are split into two triangles.
    """
    sign = 1.0 if keep_above else -1.0
    d = sign * (tris[:, :, 2] - z)  # >= 0 is kept
    inside = d >= 0
    n_in = inside.sum(axis=1)
    out_tris = [tris[n_in == 3]]
    out_parent = [keep[n_in == 3]]

    def cut(a: np.ndarray, b: np.ndarray, da: np.ndarray, db: np.ndarray) -> np.ndarray:
        t = (da / (da - db))[:, None]
        return a + (b - a) * t

    for n_keep in (1, 2):
        sel = np.flatnonzero(n_in == n_keep)
        if len(sel) == 0:
            continue
        tri, dd, ins = tris[sel], d[sel], inside[sel]
        # rotate so that the odd vertex (the single kept or the single dropped one) is first
        odd = ins if n_keep == 1 else ~ins
        k = np.argmax(odd, axis=1)
        idx = (k[:, None] + np.arange(3)[None, :]) % 3
        tri = np.take_along_axis(tri, idx[:, :, None], axis=1)
        dd = np.take_along_axis(dd, idx, axis=1)
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        ab = cut(a, b, dd[:, 0], dd[:, 1])
        ac = cut(a, c, dd[:, 0], dd[:, 2])
        if n_keep == 1:
            out_tris.append(np.stack([a, ab, ac], axis=1))
            out_parent.append(keep[sel])
        else:
            out_tris.append(np.stack([ab, b, c], axis=1))
            out_tris.append(np.stack([ab, c, ac], axis=1))
            out_parent.extend([keep[sel], keep[sel]])
    return np.concatenate(out_tris), np.concatenate(out_parent)


def _rasterise_slab(
    tris3: np.ndarray,
    z_lo: float,
    z_hi: float,
    origin: np.ndarray,
    res: float,
    shape: tuple[int, int],
    on_block: Callable[[int], None] | None = None,
) -> np.ndarray:
    """bool [H, W]: cells overlapped (positive area) by the parts of triangles in [z_lo, z_hi].
    ``on_block(blocks)``: called after each block of triangles, with the number of blocks."""
    height, width = shape
    grid = np.zeros(shape, dtype=bool)
    tris3 = np.asarray(tris3, dtype=np.float64)
    zmin, zmax = tris3[:, :, 2].min(axis=1), tris3[:, :, 2].max(axis=1)
    cand = np.flatnonzero((zmax >= z_lo) & (zmin <= z_hi))
    if len(cand) == 0:
        return grid
    normals = np.cross(tris3[:, 1] - tris3[:, 0], tris3[:, 2] - tris3[:, 0])
    tris, parent = _clip_below(tris3[cand], cand, z_lo, keep_above=True)
    tris, parent = _clip_below(tris, parent, z_hi, keep_above=False)
    n = normals[parent]
    n_len = np.linalg.norm(n, axis=1)
    valid = n_len > 0
    tris, n, n_len = tris[valid], n[valid], n_len[valid]
    # a vertical face has a zero-area shadow; push it just inside its solid (against the normal)
    offset = -_NORMAL_OFFSET * n[:, :2] / n_len[:, None]
    tri2 = tris[:, :, :2] + offset[:, None, :]
    tri2 = _bisect_until(tri2, _BISECT_EDGE)
    rel = (tri2 - origin[None, None, :]) / res  # in cell units
    span = int(np.ceil(_BISECT_EDGE / res)) + 2
    offs_r, offs_c = np.mgrid[0:span, 0:span]
    offs_r, offs_c = offs_r.ravel(), offs_c.ravel()
    eps = _SAT_EPS / res
    blocks = range(0, len(rel), _TRIANGLE_BLOCK)
    for start in blocks:
        t = rel[start : start + _TRIANGLE_BLOCK]
        r0 = np.floor(t[:, :, 1].min(axis=1)).astype(np.int64)
        c0 = np.floor(t[:, :, 0].min(axis=1)).astype(np.int64)
        rows = r0[:, None] + offs_r[None, :]
        cols = c0[:, None] + offs_c[None, :]
        hit = _triangles_overlap_cells(t, rows, cols, eps)
        ok = hit & (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
        grid[rows[ok], cols[ok]] = True
        if on_block is not None:
            on_block(len(blocks))
    return grid


def _bisect_until(tri2: np.ndarray, max_edge: float) -> np.ndarray:
    """Split 2D triangles [M, 3, 2] at the midpoint of their longest edge until all edges
    <= max_edge."""
    done = []
    while len(tri2):
        e = np.stack(
            [
                np.linalg.norm(tri2[:, 1] - tri2[:, 0], axis=1),
                np.linalg.norm(tri2[:, 2] - tri2[:, 1], axis=1),
                np.linalg.norm(tri2[:, 0] - tri2[:, 2], axis=1),
            ],
            axis=1,
        )
        longest = e.max(axis=1)
        small = longest <= max_edge
        done.append(tri2[small])
        big = tri2[~small]
        if len(big) == 0:
            break
        k = np.argmax(e[~small], axis=1)  # edge k runs from vertex k to vertex k+1
        idx = (k[:, None] + np.arange(3)[None, :]) % 3
        big = np.take_along_axis(big, idx[:, :, None], axis=1)
        a, b, c = big[:, 0], big[:, 1], big[:, 2]
        m = 0.5 * (a + b)
        tri2 = np.concatenate([np.stack([a, m, c], axis=1), np.stack([m, b, c], axis=1)])
    return np.concatenate(done) if done else tri2


def _triangles_overlap_cells(
    t: np.ndarray, rows: np.ndarray, cols: np.ndarray, eps: float
) -> np.ndarray:
    """Separating-axis test of triangles t [M, 3, 2] (cell units) against unit cells [M, K].

    True where the overlap is strictly positive (more than eps in every axis).
    """
    x0, y0 = cols.astype(np.float64), rows.astype(np.float64)
    txmin, txmax = t[:, :, 0].min(axis=1)[:, None], t[:, :, 0].max(axis=1)[:, None]
    tymin, tymax = t[:, :, 1].min(axis=1)[:, None], t[:, :, 1].max(axis=1)[:, None]
    hit = (txmin < x0 + 1 - eps) & (txmax > x0 + eps) & (tymin < y0 + 1 - eps) & (tymax > y0 + eps)
    cx, cy = x0 + 0.5, y0 + 0.5
    for k in range(3):
        p, q = t[:, k], t[:, (k + 1) % 3]
        mx, my = -(q[:, 1] - p[:, 1]), q[:, 0] - p[:, 0]
        m_len = np.hypot(mx, my)
        degenerate = m_len < 1e-12
        mx = np.where(degenerate, 0.0, mx / np.where(degenerate, 1.0, m_len))
        my = np.where(degenerate, 0.0, my / np.where(degenerate, 1.0, m_len))
        proj = t[:, :, 0] * mx[:, None] + t[:, :, 1] * my[:, None]
        pmin, pmax = proj.min(axis=1)[:, None], proj.max(axis=1)[:, None]
        centre = cx * mx[:, None] + cy * my[:, None]
        radius = 0.5 * (np.abs(mx) + np.abs(my))[:, None]
        sep = (pmin >= centre + radius - eps) | (pmax <= centre - radius + eps)
        hit &= ~(sep & ~degenerate[:, None])
    return hit


def crop_grid(grid: Grid, rows: slice, cols: slice) -> tuple[Grid, tuple[int, int]]:
    """The sub-grid grid[rows, cols] (islands relabelled within it) and its (row, col) offset."""
    r0, _, _ = rows.indices(grid.shape[0])
    c0, _, _ = cols.indices(grid.shape[1])
    free = grid.free[rows, cols]
    origin = grid.origin + np.array([c0, r0]) * grid.resolution
    sub = Grid(
        free=free,
        occupied=grid.occupied[rows, cols],
        floor=grid.floor[rows, cols],
        resolution=grid.resolution,
        origin=origin,
        floor_height=grid.floor_height,
    )
    return sub, (r0, c0)


def window_around(grid: Grid, xy: npt.ArrayLike, half_size: float) -> tuple[Grid, tuple[int, int]]:
    """The sub-grid of cells within half_size metres (Chebyshev) of the point xy."""
    (r,), (c,) = grid.world_to_cell(np.asarray(xy, dtype=np.float64).reshape(1, 2))
    k = int(np.ceil(half_size / grid.resolution)) + 1
    h, w = grid.shape
    return crop_grid(
        grid, slice(max(0, r - k), min(h, r + k + 1)), slice(max(0, c - k), min(w, c + k + 1))
    )
