"""freespace.segments_are_free_cells in one block and without np.clip's wrapper: the answers of
the implementation before (copied here as the reference) on random and degenerate segments."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from sos_bench import freespace
from sos_bench.freespace import TOUCH_EPS, segments_are_free_cells
from sos_bench.grid import Grid


def grid_of(free: np.ndarray) -> Grid:
    return Grid(
        free=free,
        occupied=~free,
        floor=np.ones_like(free),
        resolution=0.05,
        origin=np.zeros(2),
        floor_height=0.0,
    )


def reference(grid: Grid, a: npt.ArrayLike, b: npt.ArrayLike) -> np.ndarray:
    """freespace.segments_are_free_cells at ecdf7b1: bool [N], segments a[k] -> b[k] (cell units)
    touch only free cells."""
    a0 = np.asarray(a, dtype=np.float64)
    b0 = np.asarray(b, dtype=np.float64)
    a, b = np.broadcast_arrays(
        a0.reshape(-1, 2) if a0.ndim == 1 else a0, b0.reshape(-1, 2) if b0.ndim == 1 else b0
    )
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
        e = int(np.searchsorted(ends, (ends[s - 1] if s else 0) + freespace._CHUNK, side="right"))
        e = max(e, s + 1)
        counts = ncol[s:e]
        tot = int(counts.sum())
        seg = np.repeat(np.arange(s, e), counts)
        starts = np.cumsum(counts) - counts
        col = c_lo[seg] + (np.arange(tot) - np.repeat(starts, counts))
        mm0, mm1, sl, nn0 = m0[seg], m1[seg], slope[seg], n0[seg]
        xl = np.clip(col, mm0, mm1)
        xr = np.clip(col + 1, mm0, mm1)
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


def test_the_segment_test_answers_as_before_on_random_and_degenerate_segments(monkeypatch):
    rng = np.random.default_rng(11)
    free = rng.random((60, 80)) > 0.12
    free[20:40, 30] = False  # a wall with a gap
    free[28:31, 30] = True
    grid = grid_of(free)
    n = 4000
    a = rng.uniform(-2.0, 82.0, (n, 2))
    b = a + rng.normal(0.0, 6.0, (n, 2))
    # on the lattice: through cell corners, along cell edges, points, axis-aligned segments
    a[:1000] = np.round(a[:1000])
    b[:1000] = np.round(b[:1000])
    b[1000:1300] = a[1000:1300]
    b[1300:1600, 0] = a[1300:1600, 0]
    b[1600:1900, 1] = a[1600:1900, 1] + 1e-10
    a[1900:2000] = np.floor(a[1900:2000]) + TOUCH_EPS * rng.choice([-2.0, 0.5, 2.0], (100, 2))
    want = reference(grid, a, b)
    assert 0.2 < want.mean() < 0.9
    assert np.array_equal(segments_are_free_cells(grid, a, b), want)
    assert np.array_equal(segments_are_free_cells(grid, a[7], b), reference(grid, a[7], b))
    assert np.array_equal(segments_are_free_cells(grid, a[5], a[5]), reference(grid, a[5], a[5]))
    assert segments_are_free_cells(grid, a[:0], b[:0]).shape == (0,)
    # several blocks: the same answers
    monkeypatch.setattr(freespace, "_CHUNK", 64)
    assert np.array_equal(segments_are_free_cells(grid, a, b), want)
