"""Distance fields from sources with unequal initial values (docs/spec.md section 17).

``seeded_distance_field(grid, sources, values)`` is, at every free cell centre x, the least
values[c] + d(c, x) over the source cells c, where d is the length of the shortest polyline
from c's centre to x's centre through cell centres whose segments are inside the navigable grid
(``freespace``'s rule) and join centres at most SEED_REACH cells apart along each axis (48
directions). scikit-fmm marches from a zero level set and cannot take such initial values; this
is Dijkstra (scipy.sparse.csgraph) from a virtual node joined to each source c at cost values[c],
on the graph of one region (``centre_graph``, built once for many fields).

Accuracy: the values are lengths of free polylines, so never shorter than the exact Euclidean
distance between the centres in the polygon of free cells; in open space at most 0.76 % longer
(the widest angle between two of the 48 directions is 14.04 degrees: 1 / cos 7.02 deg), plus
up to about one cell per corner turned (the polyline passes through the centres beside it).
Measured on a procedural v2 scene: -1.6 % .. +1.1 % against the FMM field (median -0.05 %). The
fields serve the tour's subset programme (sos_bench/tours.py) and as the heuristic of its legs
(``geodesics.shortest_path_to_set`` with ``goal_values``), whose paths are any-angle polylines.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .freespace import segments_are_free_cells
from .grid import Grid

__all__ = ["SEED_REACH", "CentreGraph", "centre_graph", "seeded_distance_field"]

SEED_REACH = 4
"""Cells: the graph joins cell centres at most this far apart along x and along y."""


@functools.cache
def _segment_patterns() -> tuple[tuple[int, int, np.ndarray], ...]:
    """(di, dj, cells [P, 2]) per direction to a centre at most SEED_REACH cells away along each
    axis (gcd 1, one of each opposite pair): the cells, relative to the first, whose closed
    squares the segment between the two centres touches (freespace's rule, on a small grid)."""
    r = SEED_REACH
    dirs = [(i, j) for i in range(r + 1) for j in range(-r, r + 1) if math.gcd(i, abs(j)) == 1]
    dirs = [(i, j) for i, j in dirs if i > 0 or j > 0]
    a, b = np.full((len(dirs), 2), r + 1.5), np.array(dirs, dtype=np.float64)[:, ::-1] + r + 1.5
    touched = np.zeros((len(dirs), 2 * r + 3, 2 * r + 3), dtype=bool)
    for i, j in np.ndindex(touched.shape[1:]):
        free = np.ones(touched.shape[1:], dtype=bool)
        free[i, j] = False
        g = Grid(free, ~free, free, 1.0, np.zeros(2), 0.0)
        touched[:, i, j] = ~segments_are_free_cells(g, a, b)
    return tuple((i, j, np.argwhere(touched[k]) - r - 1) for k, (i, j) in enumerate(dirs))


@dataclass(frozen=True, eq=False)
class CentreGraph:
    """The graph of one region: nodes its free cells (flat indices ``cells``, row-major) and a
    last, virtual node without edges; edges the free segments between their centres at most
    SEED_REACH cells apart, both directions, weights in cells (CSR: indptr, indices, weights;
    each row's edges in the order of the directions)."""

    cells: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    weights: np.ndarray


def centre_graph(grid: Grid, region: npt.ArrayLike) -> CentreGraph:
    """The CentreGraph of the free cells of ``region`` (bool [H, W], e.g. one island; a segment
    that touches only free cells never leaves the 4-connected component it starts in)."""
    cells = np.asarray(region, dtype=bool) & grid.free
    n, p = int(cells.sum()), SEED_REACH + 1
    sub = np.pad(cells, p)
    node = np.full(sub.shape, -1, dtype=np.int64)
    node[sub] = np.arange(n)
    h, w = cells.shape

    def shifted(a: np.ndarray, di: int, dj: int) -> np.ndarray:
        """The value of the padded array a at x + (di, dj), for every cell x."""
        return a[p + di : p + di + h, p + dj : p + dj + w]

    columns, lengths = [], []
    for di, dj, touched in _segment_patterns():
        ok = cells.copy()
        for pi, pj in touched:
            ok &= shifted(sub, pi, pj)
        back = np.pad(ok, p)  # the edge x -> x - d exists where the edge x - d -> x does
        columns.append(np.where(ok, shifted(node, di, dj), -1)[cells])
        columns.append(np.where(shifted(back, -di, -dj), shifted(node, -di, -dj), -1)[cells])
        lengths += [math.hypot(di, dj)] * 2
    table = np.column_stack(columns) if n else np.zeros((0, len(columns)), dtype=np.int64)
    valid = table >= 0
    indptr = np.concatenate([[0], np.cumsum(valid.sum(axis=1)), [int(valid.sum())]])
    weights = np.broadcast_to(np.array(lengths), table.shape)[valid]
    indices = table[valid].astype(np.int32)
    return CentreGraph(np.flatnonzero(cells), indptr.astype(np.int32), indices, weights)


def seeded_distance_field(
    grid: Grid, sources: npt.ArrayLike, values: npt.ArrayLike, *, graph: CentreGraph | None = None
) -> np.ndarray:
    """float64 [H, W]: min over the source cells c (bool [H, W]; those not free, not in the
    graph or with an infinite value are ignored) of values[c] (m, float [H, W]) + the distance
    (m, module docstring) from c; inf where no source reaches.

    graph: ``centre_graph(grid, region)``, built once for several fields; by default the graph
    of the islands holding a source."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import dijkstra

    src, vals = np.asarray(sources, dtype=bool), np.asarray(values, dtype=np.float64)
    if src.shape != grid.shape or vals.shape != grid.shape:
        raise ValueError(f"sources {src.shape} and values {vals.shape} must be {grid.shape}")
    if graph is None:
        ids = np.unique(grid.islands[src & grid.free])
        graph = centre_graph(grid, np.isin(grid.islands, ids[ids > 0]))
    n, out = len(graph.cells), np.full(grid.shape, np.inf)
    seed = np.flatnonzero(src.ravel()[graph.cells] & np.isfinite(vals.ravel()[graph.cells]))
    if len(seed) == 0:
        return out
    m = sp.csr_matrix(
        (
            np.concatenate([graph.weights, vals.ravel()[graph.cells[seed]] / grid.resolution]),
            np.concatenate([graph.indices, seed.astype(np.int32)]),
            np.append(graph.indptr[:-1], np.int32(graph.indptr[-1] + len(seed))),
        ),
        shape=(n + 1, n + 1),
    )
    out.ravel()[graph.cells] = dijkstra(m, indices=n)[:n] * grid.resolution
    return out
