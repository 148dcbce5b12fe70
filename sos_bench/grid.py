"""Occupancy grid and navigable free space of a scene (spec v1, docs/spec.md "Occupancy").

Cell [i, j] (row i, column j) covers x in [origin[0] + j*res, origin[0] + (j+1)*res) and
y in [origin[1] + i*res, origin[1] + (i+1)*res); its centre is
(origin[0] + (j + 0.5) * res, origin[1] + (i + 0.5) * res). Row 0 is the smallest y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Grid:
    """free: bool [H, W], navigable after erosion by the agent radius.
    occupied: bool [H, W], obstacle cells (geometry in the body slab) before erosion.
    floor: bool [H, W], a floor surface lies beneath the cell.
    islands: int32 [H, W], connected components of ``free`` (4-connected), labelled 1..K by
        decreasing area (ties by first cell in row-major order); 0 where not free.
    resolution: cell side (m). origin: float64 [2], world x, y of the outer corner of cell [0, 0].
    floor_height: z of the floor the grid was cut at (m).
    """

    free: np.ndarray
    occupied: np.ndarray
    floor: np.ndarray
    islands: np.ndarray
    resolution: float
    origin: np.ndarray
    floor_height: float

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

    def cell_centers(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """float64 [N, 2]: world x, y of the centres of cells (rows[k], cols[k])."""
        rows = np.asarray(rows)
        cols = np.asarray(cols)
        x = self.origin[0] + (cols + 0.5) * self.resolution
        y = self.origin[1] + (rows + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def world_to_cell(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row and column (int64) of the cells containing world points xy [..., 2] (unclipped)."""
        xy = np.asarray(xy, dtype=np.float64)
        cols = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        rows = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return rows, cols

    def is_free(self, xy: np.ndarray) -> np.ndarray:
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

    def save_npz(self, path) -> None:
        """Write exactly free, occupied, resolution, origin (the documented grid file), atomically."""
        from .io_utils import atomic_write_bytes
        import io

        buf = io.BytesIO()
        np.savez_compressed(buf, free=self.free.astype(bool), occupied=self.occupied.astype(bool),
                            resolution=np.float64(self.resolution),
                            origin=np.asarray(self.origin, dtype=np.float64))
        atomic_write_bytes(path, buf.getvalue())
