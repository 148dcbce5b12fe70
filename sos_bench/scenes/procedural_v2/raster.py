"""The v2 placement raster: blocked cells of a plan at ``PLAN_RESOLUTION``, the doorways'
keep-out zones, and the placement check (a piece is placed only when it overlaps nothing and
splits no part of the robot's space; the package docstring has the rule)."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
import numpy.typing as npt

from ..building_parts import Rect
from .geometry import rect_polygon
from .records import CHECK_RADIUS, DOOR_CLEARANCE, PIECE_GAP, PLAN_RESOLUTION, SPLIT_WINDOW, Opening


class PlanRaster:
    """Blocked cells of a plan at PLAN_RESOLUTION (row 0 = smallest y), a keep-out mask for
    furniture (doorway clearances), and the placement check of the package docstring."""

    def __init__(self, x0: float, y0: float, x1: float, y1: float) -> None:
        self.origin = np.array([x0, y0])
        self.shape = (
            math.ceil((y1 - y0) / PLAN_RESOLUTION),
            math.ceil((x1 - x0) / PLAN_RESOLUTION),
        )
        self.blocked = np.zeros(self.shape, dtype=bool)
        self.keepout = np.zeros(self.shape, dtype=bool)

    def mask(self, polygon: npt.ArrayLike) -> tuple[slice, slice, np.ndarray] | None:
        """(row slice, col slice, bool mask of the cells whose centre is inside the polygon),
        or None when the polygon leaves the raster."""
        p = (np.asarray(polygon) - self.origin) / PLAN_RESOLUTION
        lo = np.floor(p.min(axis=0)).astype(int)
        hi = np.ceil(p.max(axis=0)).astype(int)
        if lo[0] < 0 or lo[1] < 0 or hi[0] > self.shape[1] or hi[1] > self.shape[0]:
            return None
        cols = np.arange(lo[0], hi[0]) + 0.5
        rows = np.arange(lo[1], hi[1]) + 0.5
        gx, gy = np.meshgrid(cols, rows)
        inside = np.ones(gx.shape, dtype=bool)
        for a, b in zip(p, np.roll(p, -1, axis=0), strict=True):
            inside &= (b[0] - a[0]) * (gy - a[1]) - (b[1] - a[1]) * (gx - a[0]) >= -1e-9
        return slice(lo[1], hi[1]), slice(lo[0], hi[0]), inside

    def fill(self, polygon: np.ndarray, target: str = "blocked") -> None:
        m = self.mask(polygon)
        if m is not None:
            rs, cs, inside = m
            getattr(self, target)[rs, cs] |= inside

    def fill_rect(self, r: Rect, target: str = "blocked") -> None:
        self.fill(r.corners, target)

    def robot_space(self, blocked: np.ndarray) -> np.ndarray:
        from scipy import ndimage

        return ndimage.distance_transform_edt(~blocked) * PLAN_RESOLUTION > CHECK_RADIUS

    def try_place(
        self,
        polygons: Iterable[npt.ArrayLike],
        *,
        gap: float = PIECE_GAP,
        respect_keepout: bool = True,
    ) -> bool:
        """Block the union of the polygons if the placement check passes; say whether it did."""
        from scipy import ndimage

        found = [self.mask(p) for p in polygons]
        masks = [m for m in found if m is not None]
        if len(masks) < len(found):
            return False
        r0 = min(m[0].start for m in masks)
        r1 = max(m[0].stop for m in masks)
        c0 = min(m[1].start for m in masks)
        c1 = max(m[1].stop for m in masks)
        win = math.ceil(SPLIT_WINDOW / PLAN_RESOLUTION)
        pad = math.ceil(CHECK_RADIUS / PLAN_RESOLUTION) + 2
        h, w = self.shape
        wr0, wr1 = max(r0 - win, 0), min(r1 + win, h)
        wc0, wc1 = max(c0 - win, 0), min(c1 + win, w)
        pr0, pr1 = max(wr0 - pad, 0), min(wr1 + pad, h)
        pc0, pc1 = max(wc0 - pad, 0), min(wc1 + pad, w)
        piece = np.zeros((pr1 - pr0, pc1 - pc0), dtype=bool)
        for rs, cs, inside in masks:
            piece[rs.start - pr0 : rs.stop - pr0, cs.start - pc0 : cs.stop - pc0] |= inside
        if not piece.any():
            return False
        before = self.blocked[pr0:pr1, pc0:pc1]
        gap_cells = round(float(gap / PLAN_RESOLUTION))
        grown = ndimage.binary_dilation(piece, iterations=gap_cells) if gap_cells else piece
        avoid = before | self.keepout[pr0:pr1, pc0:pc1] if respect_keepout else before
        if (grown & avoid).any():
            return False
        after = before | piece
        crop = (slice(wr0 - pr0, wr1 - pr0), slice(wc0 - pc0, wc1 - pc0))
        lb, _ = ndimage.label(self.robot_space(before)[crop])
        la, na = ndimage.label(self.robot_space(after)[crop])
        if na:
            pairs = np.unique(np.stack([lb[la > 0], la[la > 0]]), axis=1)
            if len(np.unique(pairs[0])) < pairs.shape[1]:
                return False  # some part of the robot's space fell in two
        self.blocked[pr0:pr1, pc0:pc1] = after
        return True


def opening_zone(o: Opening, depth: float) -> np.ndarray:
    if o.along_x:
        return rect_polygon(o.center[0], o.center[1], o.width, 2 * depth)
    return rect_polygon(o.center[0], o.center[1], 2 * depth, o.width)


def keep_out(raster: PlanRaster, o: Opening) -> None:
    raster.fill(opening_zone(o, DOOR_CLEARANCE), "keepout")
