"""Fast marching (scikit-fmm) for sos_bench.geodesics: the march itself and point fields
marched in a box around the point (docs/performance.md: the same values bit for bit).

Cell units throughout (``freespace.to_cells``); the public functions are
``geodesics.distance_field`` and the path searches.
"""

from __future__ import annotations

import numpy as np

from .freespace import segments_are_free_cells
from .grid import Grid

POINT_SOURCE_RADIUS = 2.0
"""Cells: FMM initial field radius around a point source (at least sqrt(2)/2 cell)."""


def fmm(phi: np.ndarray, region: np.ndarray, narrow: float = 0.0) -> np.ndarray:
    """Second-order FMM distance (cell units) from the zero contour of phi within ``region``
    (bool [H, W]), cropped to the region's bounding box; inf outside the region. With
    ``narrow`` > 0 the march stops at that distance: cells beyond it are inf, and every finite
    value is the full march's (the FMM accepts cells in increasing order)."""
    import skfmm

    out = np.full(phi.shape, np.inf)
    rows = np.flatnonzero(region.any(axis=1))
    cols = np.flatnonzero(region.any(axis=0))
    if len(rows) == 0:
        return out
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    sub = region[r0:r1, c0:c1]
    # scikit-fmm reads the buffer as C-contiguous: a strided view gives wrong distances
    d = skfmm.distance(
        np.ma.MaskedArray(np.ascontiguousarray(phi[r0:r1, c0:c1]), mask=np.ascontiguousarray(~sub)),
        dx=1.0,
        order=2,
        narrow=narrow,
    )
    vals = np.ma.filled(d, np.inf).astype(np.float64)
    vals[~sub] = np.inf
    out[r0:r1, c0:c1] = vals
    return out


BOX_PAD = 3
"""Cells: margin of the box of ``point_field_in_box`` beyond the limit."""


def point_field_in_box(
    grid: Grid, p: np.ndarray, limit: float, region: np.ndarray | None = None
) -> np.ndarray | None:
    """The limited point field of ``geodesics.distance_field`` (cell units) marched only in
    the box of the cells within ceil(limit) + BOX_PAD cells (Chebyshev) of p's cell, over the
    4-connected component of p's cell within the box: the field of the march over p's whole
    island bit for bit, or None when that cannot be shown. region (bool [H, W]): p's island
    when it is known (its cells in the box are marched, unlabelled: the same argument).

    Why the values are the same: scikit-fmm freezes one cell at a time (the least of a binary
    heap) and a cell's value is computed from frozen 4-neighbours only (two cells away for the
    second order, through a frozen one). Until a cell on the box's border is frozen, no cell
    outside the box or outside the component (reachable only through that border) is ever
    pushed or read, so the march in the box performs exactly the operations of the march over
    the whole island, in the same order (cells keep their row-major order), on the same phi.
    The narrow band stops both at the same pop. So when no border cell of the box (where the
    box is inside the grid) was frozen, the fields are equal; else None (the caller marches
    the island: far from the limit, a cell of the border is at least limit + BOX_PAD - 1 cells
    from p in a straight line, so this does not happen in practice)."""
    from scipy import ndimage

    h, w = grid.shape
    i, j = int(np.floor(p[1])), int(np.floor(p[0]))
    k = int(np.ceil(limit)) + BOX_PAD
    r0, r1 = max(0, i - k), min(h, i + k + 1)
    c0, c1 = max(0, j - k), min(w, j + k + 1)
    if region is None:
        labels, _ = ndimage.label(grid.free[r0:r1, c0:c1])
        box_region = labels == labels[i - r0, j - c0]
    else:
        box_region = region[r0:r1, c0:c1]
    region = np.zeros((h, w), dtype=bool)
    region[r0:r1, c0:c1] = box_region
    d, frozen = point_field_on(grid, p, region, (r0, r1, c0, c1), limit)
    border = np.zeros_like(frozen)
    if r0 > 0:
        border[0, :] = True
    if r1 < h:
        border[-1, :] = True
    if c0 > 0:
        border[:, 0] = True
    if c1 < w:
        border[:, -1] = True
    if (frozen & border).any():
        return None
    return d


def point_field_on(
    grid: Grid,
    p: np.ndarray,
    region: np.ndarray,
    box: tuple[int, int, int, int],
    limit: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The point field of ``geodesics.distance_field`` (cell units) over ``region`` (bool
    [H, W], inside the box rows r0:r1, cols c0:c1), and which cells of the box scikit-fmm
    froze (bool, the box's shape). phi is computed from the cells' own indices, so a box
    gives the whole grid's phi on its cells bit for bit."""
    r0, r1, c0, c1 = box
    i, j = int(np.floor(p[1])), int(np.floor(p[0]))
    h, w = grid.shape
    k = int(np.ceil(POINT_SOURCE_RADIUS)) + 1
    ii, jj = np.mgrid[max(0, i - k) : min(h, i + k + 1), max(0, j - k) : min(w, j + k + 1)]
    ii, jj = ii.ravel(), jj.ravel()
    centres = np.column_stack([jj + 0.5, ii + 0.5])
    dist = np.hypot(*(centres - p).T)
    near = region[ii, jj] & (dist <= POINT_SOURCE_RADIUS)
    seen = np.zeros(len(ii), dtype=bool)
    seen[near] = segments_are_free_cells(
        grid, np.broadcast_to(p, (int(near.sum()), 2)), centres[near]
    )
    rr, cc = np.mgrid[r0:r1, c0:c1]
    phi = np.hypot(cc + 0.5 - p[0], rr + 0.5 - p[1]) - POINT_SOURCE_RADIUS
    blind = near & ~seen
    # near the point but not seen from it (behind a corner or across a wall): outside the disc,
    # never on its border (a zero of phi would be a source)
    phi[ii[blind] - r0, jj[blind] - c0] = 0.5
    narrow = max(float(limit) - POINT_SOURCE_RADIUS, 1e-9) if np.isfinite(limit) else 0.0
    raw = fmm(phi, region[r0:r1, c0:c1], narrow)
    frozen = np.isfinite(raw)
    d = np.full((h, w), np.inf)
    d[r0:r1, c0:c1] = raw + POINT_SOURCE_RADIUS
    if np.isfinite(limit):
        d[d >= limit] = np.inf
    d[ii[seen], jj[seen]] = dist[seen]
    return d, frozen
