"""The free-space test: which points and segments lie inside the navigable grid, and where a
motion first touches a blocked cell (docs/spec.md section 7).

Navigable region
    Cell [i, j] is the closed square [origin + j*res, origin + (j+1)*res] x [... i ...]. A point
    or a straight segment is *inside the navigable grid* iff every cell whose closed square it
    touches is free: a segment through a cell corner touches all four cells meeting there, a
    segment along a cell edge touches the cells on both sides, and a point on the border of a
    blocked cell is not inside. Cells outside the grid count as blocked. ``segment_is_free``
    decides this exactly (a grid traversal in cell units, with a touch tolerance of TOUCH_EPS =
    1e-9 cell that errs on the side of "not free"). Two free cells that meet only at a corner
    are not connected; connected regions are the 4-connected components of ``grid.free``
    (``grid.islands``).

First contact
    ``first_contact(grid, a, b)``: how far a point can move along a -> b inside the navigable
    grid. The contact point is the first point of the segment that touches a blocked cell (an
    exact slab test against the closed squares of the blocked cells around the segment, grown
    by TOUCH_EPS, so consistent with ``segment_is_free``), backed off along the segment by
    CONTACT_BACKOFF = 1e-6 m so that the point stays strictly inside (at a grazing angle the
    back-off grows, x4 at a time, until the segment passes ``segment_is_free``).

The per-grid data (the padded blocked mask) are cached properties of the frozen ``Grid``.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from .grid import Grid

__all__ = [
    "CONTACT_BACKOFF",
    "TOUCH_EPS",
    "first_contact",
    "first_contact_face",
    "polyline_is_free",
    "segment_is_free",
    "segments_are_free",
    "segments_are_free_cells",
    "to_cells",
]

TOUCH_EPS = 1e-9
"""Cells: a segment that comes within this distance of a blocked cell's square touches it."""
CONTACT_BACKOFF = 1e-6
"""m: the contact point is backed off this far along the segment from the first touch."""

_CHUNK = 1 << 20  # column entries per vectorised block of the segment test
_CORNER_TOL = 1e-7  # cells: a touch this close to a blocked cell's corner is a corner hit


def to_cells(grid: Grid, xy: npt.ArrayLike) -> np.ndarray:
    """World xy [..., 2] in cell units: (0, 0) the outer corner of cell [0, 0], x along columns."""
    return (np.asarray(xy, dtype=np.float64) - grid.origin) / grid.resolution


# --------------------------------------------------------------------------------------------
# the segment test


def segments_are_free_cells(grid: Grid, a: npt.ArrayLike, b: npt.ArrayLike) -> np.ndarray:
    """bool [N]: segments a[k] -> b[k] in cell units (float64 [N, 2], or a single [2] point:
    (0, 0) is the outer corner of cell [0, 0], x along columns) touch only free cells."""
    a0 = np.asarray(a, dtype=np.float64)
    b0 = np.asarray(b, dtype=np.float64)
    a0 = a0.reshape(-1, 2) if a0.ndim == 1 else a0
    b0 = b0.reshape(-1, 2) if b0.ndim == 1 else b0
    a, b = (a0, b0) if a0.shape == b0.shape else np.broadcast_arrays(a0, b0)
    n = len(a)
    out = np.zeros(n, dtype=bool)
    if n == 0:
        return out
    eps = TOUCH_EPS
    h, w = grid.shape
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    inside = (lo[:, 0] > eps) & (lo[:, 1] > eps) & (hi[:, 0] < w - eps) & (hi[:, 1] < h - eps)
    idx = np.flatnonzero(inside)
    if len(idx) == 0:
        return out
    a = a[idx]
    b = b[idx]
    d = b - a
    steep = np.abs(d[:, 1]) > np.abs(d[:, 0])
    # major axis m (|dm| >= |dn|), minor axis n
    m0 = np.where(steep, a[:, 1], a[:, 0])
    n0 = np.where(steep, a[:, 0], a[:, 1])
    m1 = np.where(steep, b[:, 1], b[:, 0])
    n1 = np.where(steep, b[:, 0], b[:, 1])
    swap = m1 < m0
    m0, m1 = np.where(swap, m1, m0), np.where(swap, m0, m1)
    n0, n1 = np.where(swap, n1, n0), np.where(swap, n0, n1)
    dm = m1 - m0
    slope = np.divide(n1 - n0, dm, out=np.zeros_like(dm), where=dm > 0)
    c_lo = np.ceil(m0 - eps).astype(np.int64) - 1
    c_hi = np.floor(m1 + eps).astype(np.int64)
    ncol = c_hi - c_lo + 1
    stride = w + 2
    bf = grid.blocked_padded.ravel()
    # row/col strides of the padded grid in (major, minor) order per segment
    s_major = np.where(steep, stride, 1)
    s_minor = np.where(steep, 1, stride)
    free_out = np.empty(len(idx), dtype=bool)
    ends = np.cumsum(ncol)
    s = 0
    while s < len(idx):
        if int(ends[-1]) - (int(ends[s - 1]) if s else 0) <= _CHUNK:
            e = len(idx)  # the rest in one block
        else:
            e = int(np.searchsorted(ends, (ends[s - 1] if s else 0) + _CHUNK, side="right"))
            e = max(e, s + 1)
        counts = ncol[s:e]
        tot = int(ends[e - 1]) - (int(ends[s - 1]) if s else 0)
        seg = np.repeat(np.arange(s, e), counts)
        starts = ends[s:e] - counts - (ends[s - 1] if s else 0)
        col = c_lo[seg] + (np.arange(tot) - np.repeat(starts, counts))
        mm0, mm1, sl, nn0 = m0[seg], m1[seg], slope[seg], n0[seg]
        # np.clip(col, mm0, mm1) (mm0 <= mm1), without its wrapper
        xl = np.minimum(np.maximum(col, mm0), mm1)
        xr = np.minimum(np.maximum(col + 1, mm0), mm1)
        yl = nn0 + (xl - mm0) * sl
        yr = nn0 + (xr - mm0) * sl
        r_lo = np.ceil(np.minimum(yl, yr) - eps).astype(np.int64) - 1
        r_hi = np.floor(np.maximum(yl, yr) + eps).astype(np.int64)
        smj, smn = s_major[seg], s_minor[seg]
        base = (col + 1) * smj + (r_lo + 1) * smn
        hit = bf[base]
        for k in (1, 2):
            valid = r_lo + k <= r_hi
            hit |= valid & bf[np.where(valid, base + k * smn, 0)]
        free_out[s:e] = ~np.logical_or.reduceat(hit, starts)
        s = e
    out[idx] = free_out
    return out


def segments_are_free(grid: Grid, a: npt.ArrayLike, b: npt.ArrayLike) -> np.ndarray:
    """bool [N]: each straight segment a[k] -> b[k] (world xy; a or b may be a single [2] point)
    touches only free cells (the definition in the module docstring)."""
    return segments_are_free_cells(grid, to_cells(grid, a), to_cells(grid, b))


def segment_is_free(grid: Grid, a: npt.ArrayLike, b: npt.ArrayLike) -> bool:
    """The straight segment a -> b (world xy) touches only free cells (module docstring)."""
    return bool(segments_are_free(grid, np.reshape(a, (1, 2)), np.reshape(b, (1, 2)))[0])


def polyline_is_free(grid: Grid, points: npt.ArrayLike) -> bool:
    """Every segment of the polyline points [K, 2] (world xy) is free; a single point must be."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 1:
        return segment_is_free(grid, pts[0], pts[0])
    return bool(segments_are_free(grid, pts[:-1], pts[1:]).all())


# --------------------------------------------------------------------------------------------
# first contact


def _raw_contact(
    grid: Grid, ax: float, ay: float, dx: float, dy: float
) -> tuple[float, int | str | None, bool]:
    """The first touch of the segment (ax, ay) + t (dx, dy), t in [0, 1] (cell units), with
    the closed squares of blocked cells grown by TOUCH_EPS (the segment test's tolerance).

    Returns (t_touch, face, near): t_touch the smallest t at which the line touches a blocked
    square (inf if none in reach; <= 0 if the start touches one), face 0 (a face of constant x),
    1 (constant y), "concave" or "corner" for the cells first touched, and near = True when some
    blocked square is touched just beyond t = 1 or missed by a hair (the caller then confirms
    with segments_are_free).
    """
    eps = TOUCH_EPS
    bx, by = ax + dx, ay + dy
    c_lo = max(math.floor(min(ax, bx) - 1.0 - eps), -1)
    h, w = grid.shape
    c_hi = min(math.floor(max(ax, bx) + eps), w)
    r_lo = max(math.floor(min(ay, by) - 1.0 - eps), -1)
    r_hi = min(math.floor(max(ay, by) + eps), h)
    if c_lo > c_hi or r_lo > r_hi:  # entirely outside the padded grid: touches the ring
        return 0.0, None, False
    sub = grid.blocked_padded[r_lo + 1 : r_hi + 2, c_lo + 1 : c_hi + 2]
    rr, cc = np.nonzero(sub)
    if len(rr) == 0:
        return math.inf, None, False
    x0 = (cc + c_lo) - eps
    y0 = (rr + r_lo) - eps
    size = 1.0 + 2.0 * eps
    txe, txx = _slab(ax, dx, x0, size)
    tye, tyx = _slab(ay, dy, y0, size)
    te = np.maximum(txe, tye)
    tx = np.minimum(txx, tyx)
    hit = (te <= tx) & (tx >= 0.0)
    length = math.hypot(dx, dy)
    # a square missed by less than ~1e-6 of the step, or touched just beyond its end
    near = bool(np.any(~hit & (te - tx < 1e-6) & (tx >= -1e-6) & (te <= 1.0 + 1e-6)))
    if not hit.any():
        return math.inf, None, near
    te_hit = te[hit]
    t_touch = float(te_hit.min())
    if t_touch > 1.0:
        return t_touch, None, near or t_touch <= 1.0 + 1e-6
    if dx == 0.0 or dy == 0.0:  # axis-aligned: the face across the motion
        return t_touch, (1 if dx == 0.0 else 0), True
    # the cells touched first (within _CORNER_TOL cells along the path); a cell is touched on a
    # face of constant x when, at the touch, the point has been inside its y-slab for more than
    # _CORNER_TOL cells of travel along y (and vice versa); otherwise at its corner
    first = te_hit <= t_touch + _CORNER_TOL / length
    ex, ey = txe[hit][first], tye[hit][first]
    pure_x = bool(np.any((ex - ey) * abs(dy) > _CORNER_TOL))
    pure_y = bool(np.any((ey - ex) * abs(dx) > _CORNER_TOL))
    face: int | str
    if pure_x and pure_y:
        face = "concave"
    elif pure_x:
        face = 0
    elif pure_y:
        face = 1
    else:
        face = "corner"
    return t_touch, face, True


def _slab(a: float, d: float, lo: np.ndarray, size: float) -> tuple[np.ndarray, np.ndarray]:
    """Entry and exit t of a + t d through the slabs [lo, lo + size]."""
    if d != 0.0:
        t1 = (lo - a) / d
        t2 = (lo + size - a) / d
        return np.minimum(t1, t2), np.maximum(t1, t2)
    inside = (a >= lo) & (a <= lo + size)
    return (np.where(inside, -np.inf, np.inf), np.where(inside, np.inf, -np.inf))


def first_contact_face(grid: Grid, a: np.ndarray, b: np.ndarray) -> tuple[float, int | str | None]:
    """``first_contact`` of the segment a -> b (world xy, float64 [2]) with the kind of contact:
    (t in [0, 1], face: 0 | 1 | "concave" | "corner" | None). t = 1 and face None when the
    whole segment is inside the navigable grid; t = 0 and face None when a itself is not."""
    ua = to_cells(grid, a)
    ub = to_cells(grid, b)
    d = ub - ua
    if d[0] == 0.0 and d[1] == 0.0:
        return (1.0, None) if segment_is_free(grid, a, a) else (0.0, None)
    t_touch, face, near = _raw_contact(grid, float(ua[0]), float(ua[1]), float(d[0]), float(d[1]))
    if t_touch <= 0.0:
        return 0.0, None
    if t_touch > 1.0:
        if not near or segment_is_free(grid, a, b):
            return 1.0, None
        t_touch, face = 1.0, None  # touches at its very end (rounding): treat as a contact
    length_m = float(np.hypot(*(b - a)))
    backoff = CONTACT_BACKOFF / length_m
    t = max(0.0, t_touch - backoff)
    while t > 0.0 and not segment_is_free(grid, a, a + t * (b - a)):
        backoff *= 4.0  # a grazing approach: the back-off along the segment is not enough
        t = max(0.0, t_touch - backoff)
    return t, face


def first_contact(grid: Grid, a: npt.ArrayLike, b: npt.ArrayLike) -> tuple[float, int | None]:
    """How far the point can move along the segment a -> b (world xy) inside the navigable grid.

    Returns (t, face_axis): the segment a -> a + t (b - a) passes ``segment_is_free`` and, when
    t < 1, any segment longer by more than CONTACT_BACKOFF (1e-6 m) does not: a + t (b - a) is
    the contact point, the first point that touches a blocked cell backed off by 1e-6 m along
    the segment. face_axis: 0 when the blocked face first touched is a face of constant x (the
    wall's tangent is along y), 1 for a face of constant y (tangent along x); None when nothing
    is touched (t = 1), when a itself is not inside the navigable grid (t = 0), when a concave
    corner is hit (faces of both kinds at once), or when a convex cell corner is hit exactly
    (both cells beside the corner are free: either tangent would do).
    """
    t, face = first_contact_face(
        grid, np.asarray(a, dtype=np.float64).reshape(2), np.asarray(b, dtype=np.float64).reshape(2)
    )
    return t, (face if isinstance(face, int) else None)  # 0 or 1: the others are str or None
