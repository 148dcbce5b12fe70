"""Geodesic distances and any-angle shortest paths on the navigable grid (docs/spec.md "Paths").

Navigable region
    The definition of ``sos_bench.freespace``: a point or a segment is inside the navigable grid
    iff every cell whose closed square it touches is free (``freespace.segment_is_free``).
    Connected regions are the 4-connected components of ``grid.free`` (``grid.islands``).

Paths (``PathResult``)
    A path is a polyline from the start point to the goal point whose every segment is inside
    the navigable grid; its length is the sum of its segment lengths (m), computed from the
    returned ``points``. The returned path is the shortest such polyline up to the accuracy of
    the search below; it can only be longer than the exact Euclidean shortest path in the
    polygon of free cells (the union of free cell squares), never shorter. Its vertices are the
    start, points 1e-3 cell inside the free cell diagonal to a reflex corner of the free region
    (where the exact path would touch the corner) and the goal.

    * ``shortest_path(grid, S, G)``: the goal is the point G itself (anywhere inside a free cell).
    * ``shortest_path_to_set(grid, S, mask)`` (Alg. 1 of the paper): the goal is the nearest
      centre, by path length, of a cell of ``mask & grid.free``; the path ends at that centre
      (``goal_xy``, ``goal_cell``). Ties are broken deterministically (the same inputs give the
      same path); from the last vertex, among equally near goal centres, the first in row-major
      order (smallest row, then column) is taken.
    * ``shortest_path_to_set(grid, S, mask, goal_values=V)``: each goal cell c costs V[c] (m)
      more; the goal is the centre minimising path length + V (the shortest path to a set whose
      cells carry the cost of what follows them: a leg of a tour, sos_bench/tours.py). With V
      zero it is the path above; the field is then ``seeded_distance_field(grid, mask, V)``.
    * Unreachable goals (no goal cell, or the goal in another connected region) give ``None``.
      A start or goal point that is not inside the navigable grid raises ``PointNotFreeError``
      (a ``SosBenchError``).
    * ``geodesic_distance(grid, a, b)`` is ``shortest_path(grid, a, b).length`` (inf if
      unreachable).

Search (in place of the grid A* of Alg. 1; the result is the any-angle shortest path)
    1. A fast-marching field D (scikit-fmm, second order, on cell centres, 4-neighbour stencil,
       cropped to the start's connected region) of the geodesic distance to the goal: for a goal
       set the initial field is (Euclidean distance to the nearest goal centre - 0.5 cell), for a
       goal point (distance to the point - 2 cells) on the cells that see it; the radius is then
       added back. D serves as a near-exact A* heuristic.
    2. Descent: from the current point p (first the start) the next vertex is the candidate c
       (reflex-corner vertices and goal points) minimising |p - c| + D(c) among those that p sees
       (free segment) with D(c) < D(p); D at a corner vertex is the minimum of |q - x| + D(x)
       over the centres x of the 7 x 7 cells around it that it sees. It stops at the first goal
       chosen. With an exact D this is the exact shortest path (whose vertices are reflex corners).
    3. Exact check: an A* on the visibility graph of start, corner vertices and goals with the
       Euclidean heuristic of Alg. 1 (distance to the nearest goal, admissible), pruned by the
       descent's length, replaces the path when it finds a shorter one. It runs when the descent
       path is at most 250 cells long, at most 200 corner vertices can lie on a shorter path and
       at most 4000 goal centres are that near, and stops after its segment tests have traversed
       5e5 cells (keeping the best path found). It catches the descent's rare wrong choices
       where the FMM is misled (passages one or two cells wide and diagonal to the grid).
    4. String pulling: each vertex is joined to the farthest later vertex it sees.
    Measured against extremitypathfinder (exact, on the polygon of free cells): crops of four
    real buildings, 200 point queries and 24 goal-set queries: median 0.000 %, mean 0.001 %,
    worst 0.005 % longer than exact; random-block and salt-and-pepper grids: worst 0.02 %.

Distance fields
    ``distance_field(grid, sources)`` is the FMM field of step 1 in metres from a source set (bool
    mask, cells that are not free are ignored) or a point: float64 [H, W], 0 at source cells,
    inf on cells that are not free or not connected to a source. Its values are the FMM
    approximation: measured against exact on real buildings, median error +0.03 to +0.5 %,
    about -1 % (a few mm) at worst short, and up to 15 % long in passages one or two cells wide
    and diagonal to the grid (where the 4-neighbour stencil measures nearly Manhattan lengths);
    wrapping 180 degrees around a wall end adds about 1.3 cells. Path lengths (and
    ``geodesic_distance``) are always polyline lengths and are not affected.

    ``seeded_distance_field(grid, sources, values)`` (sos_bench/seeded_fields.py, exported
    here): min over source cells c of values[c] + the distance from c, for sources with unequal
    initial values, which scikit-fmm (marching from a zero level set) cannot take.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .errors import SosBenchError
from .freespace import segments_are_free_cells, to_cells
from .grid import Grid
from .marching import fmm, point_field_in_box, point_field_on
from .seeded_fields import CentreGraph, centre_graph, seeded_distance_field

__all__ = [
    "CentreGraph",
    "GeodesicError",
    "PathResult",
    "PointNotFreeError",
    "centre_graph",
    "distance_field",
    "geodesic_distance",
    "polyline_length",
    "seeded_distance_field",
    "shortest_path",
    "shortest_path_to_set",
]

VERTEX_OFFSET = 1e-3
"""Cells: a corner vertex sits this far along x and along y inside the free diagonal cell."""
SET_SOURCE_RADIUS = 0.5
"""Cells: FMM initial field radius around goal-set cell centres (must stay below one cell)."""
REFINE_BUDGET = 200
"""Corner vertices: the exact search runs when at most this many can lie on a shorter path..."""
REFINE_MAX_LENGTH = 250.0
"""... and the path found by the descent is at most this long (cells; the field's errors, about
half a cell, are then at most 0.4 % of the length)."""
REFINE_MAX_GOALS = 4000
"""... and at most this many goal centres are nearer to the start than that path's length."""
REFINE_MAX_WORK = 500_000
"""Cells traversed by the exact search's segment tests before it stops with the best path found
so far (a deterministic bound of its cost, about 30 ms)."""
WINDOW = 3
"""Half-width (cells) of the window over which D is evaluated at a corner vertex or a point."""
REACH_FACTOR = 1.05
REACH_PAD = 12.0
"""A path search given a guess r of its length marches its field to REACH_FACTOR x r +
REACH_PAD cells..."""
REACH_SLACK = 4.0
"""... and uses it when D at the start is at least this many cells below that limit (the
second-order march is not monotone at its end: a cell a little below its limit can be left
unreached; measured well under one cell), else marches the whole island."""


def _limited_cells(gd: _GridData, reach: float) -> float:
    return REACH_FACTOR * float(reach) / gd.res + REACH_PAD


class GeodesicError(SosBenchError):
    """A geodesic query cannot be answered as asked."""


class PointNotFreeError(GeodesicError):
    """A start or goal point is not inside the navigable grid."""

    def __init__(self, what: str, xy: npt.ArrayLike) -> None:
        self.what = what
        self.xy = np.asarray(xy, dtype=np.float64).reshape(-1)
        super().__init__(
            f"the {what} point ({self.xy[0]:.4f}, {self.xy[1]:.4f}) is not inside the navigable "
            "grid (it is outside the grid, in a blocked cell, or on the border of a blocked "
            "cell); choose a point strictly inside a free cell"
        )


@dataclass(frozen=True, eq=False)
class PathResult:
    """A shortest path. points: float64 [K, 2] world xy, K >= 2, from the start (points[0], the
    start exactly) to the goal (points[-1] == goal_xy). length: the polyline length (m).
    goal_xy: float64 [2], the goal reached (G_opt: a goal cell centre for a goal set, the goal
    point itself for a single goal). goal_cell: (row, col) of the cell containing goal_xy."""

    points: np.ndarray
    length: float
    goal_xy: np.ndarray
    goal_cell: tuple[int, int]


# --------------------------------------------------------------------------------------------
# the grid in cell units (its derived arrays are cached properties of the grid itself)


class _GridData:
    """A grid seen in cell units for one query: references to the grid's cached arrays, plus
    the corner vertices of the search (computed on first use)."""

    def __init__(self, grid: Grid) -> None:
        self.grid = grid
        self.free = grid.free
        self.h, self.w = grid.shape
        self.res = grid.resolution
        self.origin = grid.origin
        self._corners: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def labels(self) -> np.ndarray:
        """The grid's islands (computed on first use: a field in a box around a point labels
        the box only, ``marching.point_field_in_box``)."""
        return self.grid.islands

    @property
    def corners(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reflex corners of the free region: (vertex points [N, 2] in cell units, flat index of
        the cell holding each vertex [N], the three free cells around each corner [N, 3])."""
        if self._corners is None:
            self._corners = _reflex_corners(self)
        return self._corners

    def to_cells(self, xy: npt.ArrayLike) -> np.ndarray:
        return to_cells(self.grid, xy)

    def to_world(self, u: npt.ArrayLike) -> np.ndarray:
        return self.origin + np.asarray(u, dtype=np.float64) * self.res


def _reflex_corners(gd: _GridData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rr, cc, sx, sy = gd.grid.reflex_corners
    e = VERTEX_OFFSET
    pts = np.column_stack([cc + sx * e, rr + sy * e])
    # free cells around the corner: the diagonal one and the two edge neighbours
    ci = rr + np.where(sy > 0, 0, -1)  # row of the diagonal cell
    cj = cc + np.where(sx > 0, 0, -1)
    oi = rr + np.where(sy > 0, -1, 0)  # the other row / column around the corner
    oj = cc + np.where(sx > 0, -1, 0)
    w = gd.w
    cells = np.column_stack([ci * w + cj, ci * w + oj, oi * w + cj]).astype(np.int64)
    return pts, (ci * w + cj).astype(np.int64), cells


def polyline_length(points: npt.ArrayLike) -> float:
    """Sum of the segment lengths of points [K, 2]."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return float(np.hypot(*np.diff(pts, axis=0).T).sum()) if len(pts) > 1 else 0.0


# --------------------------------------------------------------------------------------------
# fast marching


def _region_of(gd: _GridData, cells_mask: np.ndarray) -> np.ndarray:
    lab = gd.labels
    ids = np.unique(lab[cells_mask])
    ids = ids[ids > 0]
    return np.isin(lab, ids) if len(ids) else np.zeros_like(gd.free)


def _set_field_cells(
    gd: _GridData, sources: np.ndarray, region: np.ndarray | None = None, limit: float = np.inf
) -> np.ndarray:
    """FMM field (cell units) to the centres of the source cells (bool [H, W], free); with a
    finite ``limit`` (cell units) only up to it: inf beyond, the full field's values below."""
    d = _set_field_window(gd, sources, region, limit, strict=False)
    assert d is not None
    return d


def _set_field_window(
    gd: _GridData, sources: np.ndarray, region: np.ndarray | None, limit: float, strict: bool
) -> np.ndarray | None:
    """``_set_field_cells``; strict: None when the march of a limit's window froze a cell of
    its border (the window's field is then not shown to be the island's, as in
    marching.point_field_in_box)."""
    from scipy import ndimage

    if region is None:
        region = _region_of(gd, sources)
    sources = sources & region
    if not sources.any():
        return np.full(sources.shape, np.inf)
    border = None
    if np.isfinite(limit):
        # no cell nearer than the limit lies farther than it from the sources in a straight line
        pad = int(np.ceil(limit)) + 2
        src_rows = np.flatnonzero(sources.any(axis=1))
        src_cols = np.flatnonzero(sources.any(axis=0))
        w0, w1 = max(src_rows[0] - pad, 0), min(src_rows[-1] + 1 + pad, gd.h)
        v0, v1 = max(src_cols[0] - pad, 0), min(src_cols[-1] + 1 + pad, gd.w)
        window = np.zeros_like(region)
        window[w0:w1, v0:v1] = True
        region = region & window
        if strict:  # the window's sides inside the grid
            border = np.zeros_like(region)
            if w0 > 0:
                border[w0, v0:v1] = True
            if w1 < gd.h:
                border[w1 - 1, v0:v1] = True
            if v0 > 0:
                border[w0:w1, v0] = True
            if v1 < gd.w:
                border[w0:w1, v1 - 1] = True
    rows = np.flatnonzero(region.any(axis=1))
    cols = np.flatnonzero(region.any(axis=0))
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    phi = np.ones(sources.shape)
    phi[r0:r1, c0:c1] = ndimage.distance_transform_edt(~sources[r0:r1, c0:c1])
    phi -= SET_SOURCE_RADIUS
    narrow = max(float(limit) - SET_SOURCE_RADIUS, 1e-9) if np.isfinite(limit) else 0.0
    d = fmm(phi, region, narrow) + SET_SOURCE_RADIUS
    if border is not None and np.isfinite(d[border]).any():
        return None
    if np.isfinite(limit):
        d[d >= limit] = np.inf
    d[sources] = 0.0
    return d


def _point_field_cells(
    gd: _GridData, p: np.ndarray, region: np.ndarray | None = None, limit: float = np.inf
) -> np.ndarray:
    """FMM field (cell units) to the point p (cell units, inside the navigable grid); with a
    finite ``limit`` (cell units) only up to it: inf at and beyond, the full field's values
    below (the march stops there: _fmm's narrow band; marched in a box around p where that
    gives the same values, ``marching.point_field_in_box``)."""
    if region is None and np.isfinite(limit):
        boxed = point_field_in_box(gd.grid, p, limit)
        if boxed is not None:
            return boxed
    i, j = int(np.floor(p[1])), int(np.floor(p[0]))
    if region is None:
        region = gd.labels == gd.labels[i, j]
    return point_field_on(gd.grid, p, region, (0, gd.h, 0, gd.w), limit)[0]


def _check_point(gd: _GridData, xy: npt.ArrayLike, what: str) -> np.ndarray:
    point = np.asarray(xy, dtype=np.float64).reshape(-1)
    if point.shape != (2,) or not np.all(np.isfinite(point)):
        raise ValueError(f"the {what} point must be a finite (x, y) pair, got {point!r}")
    u = gd.to_cells(point)
    if not segments_are_free_cells(gd.grid, u[None], u[None])[0]:
        raise PointNotFreeError(what, point)
    return u


def distance_field(grid: Grid, sources: npt.ArrayLike, limit: float | None = None) -> np.ndarray:
    """float64 [H, W]: geodesic distance (m, FMM) from ``sources`` to every cell centre; 0 at
    source cells, inf where not free or not connected to a source.

    sources: bool [H, W] mask of source cells (cells that are not free are ignored), or a world
    point (x, y) inside the navigable grid (distance to that point).
    limit (m): march only that far; cells at or beyond it are inf and every finite value is
    bit for bit the full field's (a fraction of the cost for a near goal). A point source's
    cells within the limit of the disc around it (POINT_SOURCE_RADIUS) keep their exact
    distances.
    """
    gd = _GridData(grid)
    src = np.asarray(sources)
    cells_limit = np.inf if limit is None else float(limit) / gd.res
    if src.shape == gd.free.shape and src.dtype == bool:
        return _set_field_cells(gd, src & gd.free, limit=cells_limit) * gd.res
    if src.size == 2:
        u = _check_point(gd, src, "source")
        return _point_field_cells(gd, u, limit=cells_limit) * gd.res
    raise ValueError(
        f"sources must be a bool mask of shape {gd.free.shape} or an (x, y) point, "
        f"got an array of shape {src.shape} and dtype {src.dtype}"
    )


# --------------------------------------------------------------------------------------------
# path search

_OFFS = np.stack(list(np.mgrid[-WINDOW : WINDOW + 1, -WINDOW : WINDOW + 1]), axis=-1).reshape(-1, 2)


def _local_values(gd: _GridData, dflat: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """D at points pts [N, 2] (cell units): min over the centres x of the window cells that the
    point sees of |p - x| + D(x)."""
    n = len(pts)
    if n == 0:
        return np.zeros(0)
    i = np.floor(pts[:, 1]).astype(np.int64)
    j = np.floor(pts[:, 0]).astype(np.int64)
    ii = i[:, None] + _OFFS[None, :, 0]
    jj = j[:, None] + _OFFS[None, :, 1]
    ok = (ii >= 0) & (ii < gd.h) & (jj >= 0) & (jj < gd.w)
    flat = np.where(ok, ii * gd.w + jj, 0)
    dv = np.where(ok, dflat[flat], np.inf)
    ok &= np.isfinite(dv)
    centres = np.stack([jj + 0.5, ii + 0.5], axis=-1)
    dist = np.hypot(centres[..., 0] - pts[:, None, 0], centres[..., 1] - pts[:, None, 1])
    cand = dist + dv
    ok &= cand < np.inf
    sel = np.flatnonzero(ok.ravel())
    seen = np.zeros(ok.size, dtype=bool)
    p_rep = np.repeat(pts, ok.shape[1], axis=0)
    seen[sel] = segments_are_free_cells(gd.grid, p_rep[sel], centres.reshape(-1, 2)[sel])
    val = np.where(seen.reshape(ok.shape), cand, np.inf)
    return val.min(axis=1)


def _segments_free_staged(gd: _GridData, p: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """bool [N]: p sees targets[k]; tests the part near p first (most blocked segments from a
    corner vertex are blocked there), then the rest of the surviving segments."""
    d = targets - p
    length = np.maximum(np.abs(d[:, 0]), np.abs(d[:, 1]))
    if length.sum() <= 4096:
        return segments_are_free_cells(gd.grid, p, targets)
    ok = np.ones(len(targets), dtype=bool)
    done = 0.0
    for reach in (8.0, 64.0, np.inf):
        sel = np.flatnonzero(ok & (length > done))
        if len(sel) == 0:
            break
        t0 = np.minimum(1.0, done / np.maximum(length[sel], 1e-300))[:, None]
        t1 = np.minimum(1.0, reach / np.maximum(length[sel], 1e-300))[:, None]
        a = np.where(t0 > 0, p + d[sel] * t0, p)
        b = np.where(t1 < 1, p + d[sel] * t1, targets[sel])
        ok[sel] = segments_are_free_cells(gd.grid, a, b)
        done = reach
    return ok


def _first_free(gd: _GridData, p: np.ndarray, targets: np.ndarray) -> int:
    """Index of the first target (in order) that p sees, or -1."""
    n = len(targets)
    s, size = 0, 32
    while s < n:
        e = min(n, s + size)
        ok = _segments_free_staged(gd, p, targets[s:e])
        if ok.any():
            return s + int(np.argmax(ok))
        s, size = e, size * 4
    return -1


def _slack(v: float) -> tuple[float, float]:
    """Band (below, above D(p)) in which the next vertex's |p - c| + D(c) is searched; the FMM
    field's violations of the triangle inequality measured on real maps stay within 1.7 cells."""
    return 0.005 * v + 3.0, 0.02 * v + 3.0


def _to_goals(goals: np.ndarray, p: np.ndarray, cost: np.ndarray | None) -> np.ndarray:
    """|p - g| (cells), plus each goal's cost (cells) when there are costs."""
    d = np.hypot(goals[:, 0] - p[0], goals[:, 1] - p[1])
    return d if cost is None else d + cost


def _descend(
    gd: _GridData,
    dflat: np.ndarray,
    start: np.ndarray,
    goals: np.ndarray,
    island: int,
    cost: np.ndarray | None = None,
    limit: float = np.inf,
) -> tuple[list[np.ndarray], int] | None:
    """Greedy exact-heuristic descent (module docstring, step 2); a goal's key is its distance
    plus its cost. Returns (vertices in cell units, index of the goal reached).

    limit (cells): dflat is a field marched only so far (inf beyond, its finite values the
    whole field's) with every cell below ``limit`` reached; None when D at the start is not
    below it, or the descent would need the fallback. The descent reads D only through
    minima of |p - x| + D(x) and keeps only values below D at the start, so below the limit
    it makes the whole field's choices and returns the same path."""
    pts_all, vcell, _ = gd.corners
    keep = gd.labels.ravel()[vcell] == island
    vpts = pts_all[keep]
    vval_cheap = _cheap_values(gd, dflat, keep)
    vval = np.full(len(vpts), np.nan)
    cur = start
    cur_val = float(_local_values(gd, dflat, start[None])[0])
    limited = bool(np.isfinite(limit))
    if limited and not cur_val < limit:
        return None
    path = [start]
    for _ in range(len(vpts) + 2):
        dv = np.hypot(vpts[:, 0] - cur[0], vpts[:, 1] - cur[1])
        best_v = np.where(np.isnan(vval), vval_cheap, vval)
        below, above = _slack(cur_val)
        lo, hi = cur_val - below, cur_val + above
        dg = _to_goals(goals, cur, cost)
        for wide in (False, True):
            prog = (best_v < cur_val - 1e-9) & (dv > 1e-9)
            if not wide:
                vv = dv + best_v
                prog &= (vv >= lo) & (vv <= hi)
            cv = np.flatnonzero(prog)
            todo = cv[np.isnan(vval[cv])]
            if len(todo):
                vval[todo] = _local_values(gd, dflat, vpts[todo])
                best_v[todo] = vval[todo]
            vv = dv[cv] + best_v[cv]
            okv = best_v[cv] < cur_val - 1e-9
            if not wide:
                okv &= (vv >= lo) & (vv <= hi)
            cv, vv = cv[okv], vv[okv]
            cg = np.flatnonzero((dg >= lo) & (dg <= hi)) if not wide else np.arange(len(goals))
            keys = np.concatenate([dg[cg], vv])
            kind = np.concatenate([np.zeros(len(cg), np.int8), np.ones(len(cv), np.int8)])
            ids = np.concatenate([cg, cv])
            order = np.lexsort((ids, kind, keys))
            targets = np.concatenate([goals[cg], vpts[cv]])[order]
            k = _first_free(gd, cur, targets)
            if k >= 0:
                break
        else:
            return None if limited else _cell_descent(gd, dflat, cur, goals, path, cost)
        o = order[k]
        if kind[o] == 0:
            path.append(goals[ids[o]])
            return path, int(ids[o])
        cur = vpts[ids[o]]
        cur_val = float(best_v[ids[o]])
        path.append(cur)
    return None if limited else _cell_descent(gd, dflat, cur, goals, path, cost)


def _cheap_values(gd: _GridData, dflat: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Upper bounds of D at corner vertices from the three free cells around each corner."""
    pts, _, cells = gd.corners
    pts, cells = pts[keep], cells[keep]
    ci, cj = np.divmod(cells, gd.w)
    dist = np.hypot(cj + 0.5 - pts[:, None, 0], ci + 0.5 - pts[:, None, 1])
    return (dflat[cells] + dist).min(axis=1)


def _cell_descent(
    gd: _GridData,
    dflat: np.ndarray,
    cur: np.ndarray,
    goals: np.ndarray,
    path: list[np.ndarray],
    cost: np.ndarray | None = None,
) -> tuple[list[np.ndarray], int]:
    """Fallback: through the current cell's centre, then to the 4-neighbour of least D until a
    goal is seen. Always succeeds inside a connected region; not used in practice."""
    path = list(path)
    i, j = int(np.floor(cur[1])), int(np.floor(cur[0]))
    for _ in range(gd.h * gd.w + 1):
        here = np.array([j + 0.5, i + 0.5])
        order = np.lexsort((np.arange(len(goals)), _to_goals(goals, here, cost)))
        if not np.allclose(path[-1], here):
            path.append(here)
        k = _first_free(gd, here, goals[order[:64]])
        if k >= 0:
            path.append(goals[order[k]])
            return path, int(order[k])
        best, bi, bj = dflat[i * gd.w + j], i, j
        for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            ni, nj = i + di, j + dj
            if 0 <= ni < gd.h and 0 <= nj < gd.w and dflat[ni * gd.w + nj] < best:
                best, bi, bj = dflat[ni * gd.w + nj], ni, nj
        if (bi, bj) == (i, j):
            break
        i, j = bi, bj
    raise GeodesicError("internal error: the path search did not reach the goal")


def _refine(
    gd: _GridData,
    start: np.ndarray,
    goals: np.ndarray,
    island: int,
    upper: float,
    goal_mask: np.ndarray | None = None,
    cost: np.ndarray | None = None,
) -> tuple[list[np.ndarray], int] | None:
    """Exact A* on the visibility graph of start, corner vertices and goals, with the admissible
    Euclidean heuristic of Alg. 1 (distance to the nearest goal), pruned by the length ``upper``
    of the path found by the descent. Only run when the pruned graph is small (at most
    REFINE_BUDGET corner vertices can lie on a shorter path): short paths, where the field's
    sub-cell errors would be a visible share of the length. Returns (vertices, goal index) of a
    path shorter than ``upper`` or None. With goal costs (cells) a path's key is its length plus
    its goal's cost, ``upper`` the descent's key; the length limit applies to the path."""
    if upper - (0.0 if cost is None else float(cost.min())) > REFINE_MAX_LENGTH:
        return None
    pts_all, vcell, _ = gd.corners
    vpts = pts_all[gd.labels.ravel()[vcell] == island]
    ds = np.hypot(vpts[:, 0] - start[0], vpts[:, 1] - start[1])
    vpts, ds = vpts[ds < upper], ds[ds < upper]
    gidx = np.flatnonzero(_to_goals(goals, start, cost) < upper)
    if len(gidx) == 0 or len(gidx) > REFINE_MAX_GOALS or len(vpts) > 8 * REFINE_BUDGET:
        return None
    gpts = goals[gidx]
    if goal_mask is None or len(gidx) <= 64:
        h = np.full(len(vpts), np.inf)
        for s in range(0, len(gpts), 256):
            g = gpts[s : s + 256]
            h = np.minimum(
                h,
                np.hypot(vpts[:, None, 0] - g[None, :, 0], vpts[:, None, 1] - g[None, :, 1]).min(
                    axis=1
                ),
            )
    else:
        from scipy import ndimage

        # Euclidean distance from the vertex's cell centre to the nearest goal centre, less the
        # vertex's distance to that centre: a lower bound (admissible, maybe not consistent)
        ci = np.floor(vpts[:, 1]).astype(np.int64)
        cj = np.floor(vpts[:, 0]).astype(np.int64)
        r0, c0 = max(0, int(start[1] - upper) - 1), max(0, int(start[0] - upper) - 1)
        r1, c1 = int(start[1] + upper) + 2, int(start[0] + upper) + 2
        edt = ndimage.distance_transform_edt(~goal_mask[r0:r1, c0:c1])
        off = np.hypot(vpts[:, 0] - (cj + 0.5), vpts[:, 1] - (ci + 0.5))
        h = np.maximum(edt[ci - r0, cj - c0] - off, 0.0)
    gcost = None if cost is None else cost[gidx]
    if gcost is not None:
        h = h + gcost.min()
    keep = ds + h < upper - 1e-9
    vpts, h = vpts[keep], h[keep]
    if len(vpts) > REFINE_BUDGET:
        return None
    n = len(vpts)
    pos = np.vstack([start[None], vpts])
    hh = np.concatenate([[0.0], h])
    g_cost = np.full(n + 1, np.inf)
    g_cost[0] = 0.0
    parent = np.full(n + 1, -1)
    heap = [(0.0, 0)]
    best, best_goal, best_parent = upper - 1e-9, -1, -1
    goal_order = np.arange(len(gpts))
    work = 0.0
    while heap and work < REFINE_MAX_WORK:
        f, u = heapq.heappop(heap)
        if f > g_cost[u] + hh[u] + 1e-12:
            continue  # stale entry
        if f >= best:
            break
        p, gu = pos[u], g_cost[u]
        dg = np.hypot(gpts[:, 0] - p[0], gpts[:, 1] - p[1])
        key = dg if gcost is None else dg + gcost
        cg = np.flatnonzero(gu + key < best)
        dv = np.hypot(vpts[:, 0] - p[0], vpts[:, 1] - p[1])
        new = gu + dv
        cand = np.flatnonzero((new + h < best) & (new < g_cost[1:] - 1e-12))
        if len(cg) + len(cand) == 0:
            continue
        work += dg[cg].sum() + dv[cand].sum()
        ok = _segments_free_staged(gd, p, np.concatenate([gpts[cg], vpts[cand]]))
        seen_g = cg[ok[: len(cg)]]
        if len(seen_g):
            k = seen_g[np.lexsort((goal_order[seen_g], key[seen_g]))[0]]
            if gu + key[k] < best:
                best, best_goal, best_parent = gu + key[k], int(k), u
        ok = ok[len(cg) :]
        if len(cand):
            for c in cand[ok]:
                g_cost[c + 1] = new[c]
                parent[c + 1] = u
                heapq.heappush(heap, (new[c] + h[c], c + 1))
    if best_goal < 0:
        return None
    chain = [best_parent]
    while chain[-1] > 0:
        chain.append(int(parent[chain[-1]]))
    path = [pos[i] for i in reversed(chain)] + [gpts[best_goal]]
    return path, int(gidx[best_goal])


def _pull(gd: _GridData, path: list[np.ndarray]) -> np.ndarray:
    """String pulling: from each kept vertex jump to the farthest later vertex it sees."""
    pts = np.asarray(path, dtype=np.float64)
    out = [pts[0]]
    i = 0
    while i < len(pts) - 1:
        later = pts[i + 1 :]
        ok = segments_are_free_cells(gd.grid, np.broadcast_to(pts[i], later.shape), later)
        j = i + 1 + int(np.flatnonzero(ok)[-1]) if ok.any() else i + 1
        out.append(pts[j])
        i = j
    return np.asarray(out)


def _result(
    gd: _GridData,
    path_cells: np.ndarray,
    start_xy: np.ndarray,
    goal_xy: np.ndarray,
    goal_cell: tuple[int, int],
) -> PathResult:
    pts = gd.to_world(path_cells)
    pts[0] = start_xy
    pts[-1] = goal_xy
    if len(pts) == 1:
        pts = np.vstack([pts, pts])
    pts.setflags(write=False)
    goal_xy = goal_xy.copy()
    goal_xy.setflags(write=False)
    return PathResult(
        points=pts,
        length=polyline_length(pts),
        goal_xy=goal_xy,
        goal_cell=(int(goal_cell[0]), int(goal_cell[1])),
    )


def shortest_path_to_set(
    grid: Grid,
    start_xy: npt.ArrayLike,
    goal_mask: npt.ArrayLike,
    *,
    field: npt.ArrayLike | None = None,
    goal_values: npt.ArrayLike | None = None,
    reach: float | None = None,
) -> PathResult | None:
    """Alg. 1: the shortest path from start_xy to the nearest centre of a cell of ``goal_mask``
    (bool [H, W]; cells that are not free are ignored). None when no goal cell is reachable.

    field: optionally ``distance_field(grid, goal_mask)`` computed once for several starts.
    goal_values: float [H, W] (m), a cost added at each goal cell (inf: not a goal); the goal is
    then the centre of least length + cost, field ``seeded_distance_field(grid, goal_mask,
    goal_values)`` (by default computed here).
    reach (m): a guess of the path's length (speed only, never the result): the field is
    marched only a little beyond it when that gives the same path (``_limited_cells``).
    Raises PointNotFreeError when the start is not inside the navigable grid.
    """
    gd = _GridData(grid)
    s = _check_point(gd, start_xy, "start")
    mask = np.asarray(goal_mask, dtype=bool)
    if mask.shape != gd.free.shape:
        raise ValueError(f"goal_mask has shape {mask.shape}, the grid {gd.free.shape}")
    island = int(gd.labels[int(np.floor(s[1])), int(np.floor(s[0]))])
    region = gd.labels == island
    goals_m = mask & region
    values = None if goal_values is None else np.asarray(goal_values, dtype=np.float64) / gd.res
    if values is not None:
        goals_m &= np.isfinite(values)
    if not goals_m.any():
        return None
    gi, gj = np.nonzero(goals_m)  # row-major order: the tie rule
    goals = np.column_stack([gj + 0.5, gi + 0.5])
    cost = None if values is None else values[gi, gj]
    found = None
    if field is None and values is None and reach is not None:
        limit = _limited_cells(gd, reach)
        near = _set_field_window(gd, goals_m, region, limit, strict=True)
        if near is not None:
            found = _descend(gd, near.ravel(), s, goals, island, limit=limit - REACH_SLACK)
    if found is None:
        if field is not None:
            d = np.where(region, np.asarray(field, dtype=np.float64) / gd.res, np.inf)
        elif values is None:
            d = _set_field_cells(gd, goals_m, region)
        else:
            d = seeded_distance_field(grid, goals_m, np.asarray(goal_values)) / gd.res
        found = _descend(gd, d.ravel(), s, goals, island, cost)
    assert found is not None
    vertices, k = found
    path = _pull(gd, vertices)
    upper = polyline_length(path) + (0.0 if cost is None else cost[k])
    better = _refine(gd, s, goals, island, upper, goals_m, cost)
    if better is not None:
        vertices, k = better
        path = _pull(gd, vertices)
    goal_xy = grid.cell_centers(gi[k], gj[k]).astype(np.float64)
    return _result(
        gd, path, np.asarray(start_xy, dtype=np.float64).reshape(2), goal_xy, (gi[k], gj[k])
    )


def shortest_path(
    grid: Grid, start_xy: npt.ArrayLike, goal_xy: npt.ArrayLike, *, reach: float | None = None
) -> PathResult | None:
    """The shortest path from start_xy to the point goal_xy (both world xy strictly inside free
    cells). None when the goal is in another connected region. Raises PointNotFreeError.
    reach (m): as in ``shortest_path_to_set`` (speed only, never the result)."""
    gd = _GridData(grid)
    s = _check_point(gd, start_xy, "start")
    g = _check_point(gd, goal_xy, "goal")
    lab = gd.labels
    island = int(lab[int(np.floor(s[1])), int(np.floor(s[0]))])
    gcell = (int(np.floor(g[1])), int(np.floor(g[0])))
    if lab[gcell] != island:
        return None
    start = np.asarray(start_xy, dtype=np.float64).reshape(2)
    goal = np.asarray(goal_xy, dtype=np.float64).reshape(2)
    if segments_are_free_cells(gd.grid, s[None], g[None])[0]:
        return _result(gd, np.array([s, g]), start, goal, gcell)
    region = lab == island
    found = None
    if reach is not None:
        limit = _limited_cells(gd, reach)
        near = point_field_in_box(grid, g, limit, region)
        if near is not None:
            found = _descend(gd, near.ravel(), s, g[None], island, limit=limit - REACH_SLACK)
    if found is None:
        d = _point_field_cells(gd, g, region)
        found = _descend(gd, d.ravel(), s, g[None], island)
    assert found is not None
    vertices, _ = found
    path = _pull(gd, vertices)
    better = _refine(gd, s, g[None], island, polyline_length(path))
    if better is not None:
        path = _pull(gd, better[0])
    return _result(gd, path, start, goal, gcell)


def geodesic_distance(grid: Grid, a_xy: npt.ArrayLike, b_xy: npt.ArrayLike) -> float:
    """Length (m) of ``shortest_path(grid, a_xy, b_xy)``; inf when unreachable."""
    res = shortest_path(grid, a_xy, b_xy)
    return float("inf") if res is None else res.length
