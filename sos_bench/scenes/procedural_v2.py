"""Procedural buildings v2 (``procedural-v2:SEED``): traits taken from real buildings.

Version 1 (``procedural.py``, ``procedural:SEED``) stays as it is; v2 is a separate family whose
traits come from the real test buildings (docs/scenes.md, "procedural-v2"). World frame z up,
metres, floor at z = 0. Everything is drawn from ``numpy.random.Generator``s spawned from
``SeedSequence(seed)``: the same seed gives the same mesh bytes.

A seed first picks a **family**:

* ``apartment``: a v1 apartment plan (its rooms, corridor and doors; a v1 seed drawn from ours)
  with wide openings cut between neighbouring rooms (open plan, L- and T-shaped spaces) and
  v2 furniture.
* ``office``: a floor of rows of offices along a corridor, and on the other side either more
  offices or an open-plan area of cubicles (desks on legs behind 1.1-1.6 m partitions).
* ``hall``: a lobby (walls 2.7-3.5 m high) with pillars, cafe tables, sofa groups, a reception
  counter and plants, sometimes side rooms; L-shaped when a solid core fills one corner.
* ``slam``: an apartment, office or hall plan drawn as a SLAM occupancy map (0.05 m cells): ragged
  walls, gaps in walls, windows with laser streaks into an unknown outside, thin occupied
  streaks and leg dots where furniture stands, unknown blobs; extruded as ROS maps are
  (``rosmaps.occupancy_mesh``, walls 2.5 m high over occupied and unknown cells).

Furniture (mesh families): free-standing groups (tables with chairs, kitchen islands, sofa
groups, beds standing free on three sides), pieces at any angle, round pieces (tables, pillars,
plants, bins), tables and chairs on legs, low clutter, and pieces against walls (shelves,
wardrobes, cabinets, desks). Some corners are cut by slanted wall prisms. Half of the buildings
are turned by a random angle about z.

Navigability is kept by construction and checked on a plan raster (``PLAN_RESOLUTION``): a
piece (or group) is placed only when it overlaps nothing (with ``PIECE_GAP``), stays out of every
doorway's clearance zone and does not split the robot's space locally: within ``SPLIT_WINDOW``
of the piece, free space eroded by ``CHECK_RADIUS`` (more than the robot's radius, for the
raster's and the rotation's error) must not fall into more parts than before. So furniture never
seals a room or a doorway, and every doorway is at least 0.8 m wide.

The mesh: an upward floor quad and a downward ceiling quad (``wall_height`` + 0.01 m) over the
footprint, then one closed convex prism (fan-triangulated caps, outward normals) per wall piece
and furniture part; SLAM plans use the ROS-map extrusion instead, with the same ceiling.
Coordinates are rounded to 1 mm.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import lru_cache
from itertools import pairwise

import numpy as np
import numpy.typing as npt

from .procedural import Rect, procedural_layout
from .scene import Scene, mesh_digest

__all__ = [
    "CHECK_RADIUS",
    "FAMILIES",
    "GENERATOR_VERSION",
    "PLAN_RESOLUTION",
    "TRAITS",
    "Opening",
    "PlanV2",
    "Solid",
    "build_procedural_v2_plan",
    "plan_mesh",
    "procedural_v2_family",
    "procedural_v2_plan",
    "procedural_v2_scene",
]

GENERATOR_VERSION = "2"
FAMILIES = ("apartment", "office", "hall", "slam")
FAMILY_WEIGHTS = (0.3, 0.25, 0.2, 0.25)
TRAITS = (
    "free-standing",
    "rotated",
    "round",
    "legs",
    "clutter",
    "open-plan",
    "l-shape",
    "hall",
    "pillars",
    "office-rows",
    "cubicles",
    "slanted-walls",
    "turned",
    "slam",
    "ragged",
    "gaps",
    "streaks",
    "unknown",
)

PLAN_RESOLUTION = 0.05  # m, the placement raster
CHECK_RADIUS = 0.25  # m, erosion of the placement check (robot radius 0.1 + margins)
SPLIT_WINDOW = 1.5  # m around a piece in which the split check runs
PIECE_GAP = 0.1  # m kept between a new piece and everything else
DOOR_CLEARANCE = 0.8  # m kept free of furniture in front of and behind a doorway
WALL_THICKNESS = 0.12
WALL_HEIGHT = 2.5
CEILING_GAP = 0.01
HALL_WALL_HEIGHT = (2.7, 3.5)
DOOR_WIDTH = (0.85, 1.1)
DOOR_MARGIN = 0.15
SLAM_MARGIN = 1.0  # m of unknown outside a SLAM plan's outer walls
RAGGED_MIN_PART = 1.0  # m^2: ragged walls may cut off nothing larger than this
SLAM_AREA_PER_TRACE = 4.0  # m^2 of room per furniture trace (beyond 1-3 per room)
SLAM_SPECKS = 0.01  # share of cells within 0.5 m of a wall that are specks of noise
SLAM_GAP_PROBABILITY = 0.5  # per wall piece
SLAM_BASES = ("apartment", "office", "hall")
SLAM_BASE_WEIGHTS = (0.35, 0.4, 0.25)
CIRCLE_SIDES = 16
TURN_PROBABILITY = 0.5
PLACEMENT_ATTEMPTS = 8

FREE, OCCUPIED, UNKNOWN = 0, 1, -1


# ---------------------------------------------------------------------------------------------
# Records


@dataclass(frozen=True)
class Solid:
    """A closed vertical prism: convex footprint ``polygon`` (counter-clockwise, [K, 2], plan
    frame) from z0 to z1. kind: what it is part of ('wall', 'table', 'chair', ...)."""

    kind: str
    polygon: tuple[tuple[float, float], ...]
    z0: float
    z1: float


@dataclass(frozen=True)
class Opening:
    """A doorway or wide opening between two spaces: centre (plan frame), width across it,
    and whether its wall runs along x."""

    center: tuple[float, float]
    width: float
    along_x: bool
    wide: bool = False


@dataclass(frozen=True, eq=False)
class PlanV2:
    """A v2 building in its plan frame; ``turn`` (rad about z, then ``shift``) places it in the
    world. spaces: (kind, Rect) clear floor of each room, corridor or hall. state: for the
    'slam' family, the int8 occupancy map (row 0 = smallest y, cell ``PLAN_RESOLUTION``,
    origin at ``-SLAM_MARGIN``), else None. traits: the traits this plan shows."""

    seed: int
    family: str
    size: tuple[float, float]
    wall_height: float
    turn: float
    spaces: tuple[tuple[str, Rect], ...]
    openings: tuple[Opening, ...]
    solids: tuple[Solid, ...]
    traits: tuple[str, ...]
    state: np.ndarray | None = None

    @property
    def ceiling_height(self) -> float:
        return round(self.wall_height + CEILING_GAP, 3)

    def to_world(self, xy: npt.ArrayLike) -> np.ndarray:
        """World x, y of plan-frame points [..., 2]."""
        points = np.asarray(xy, dtype=np.float64)
        c, s = math.cos(self.turn), math.sin(self.turn)
        return points @ np.array([[c, s], [-s, c]])


# ---------------------------------------------------------------------------------------------
# Geometry helpers


def _rect_polygon(cx: float, cy: float, sx: float, sy: float, yaw: float = 0.0) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]]) / 2
    return local @ np.array([[c, s], [-s, c]]) + [cx, cy]


def _circle_polygon(cx: float, cy: float, r: float, sides: int = CIRCLE_SIDES) -> np.ndarray:
    a = np.arange(sides) * (2 * math.pi / sides)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def _rect_to_polygon(r: Rect) -> np.ndarray:
    return np.array([[r.x0, r.y0], [r.x1, r.y0], [r.x1, r.y1], [r.x0, r.y1]], dtype=np.float64)


_Group = tuple[list["_Part"], tuple[str, ...]]
"""A furniture builder's parts (piece frame) and the traits they show."""


@dataclass(frozen=True)
class _Part:
    """A furniture part in its piece's frame (front towards +y)."""

    kind: str
    polygon: np.ndarray
    z0: float
    z1: float


def _box(
    kind: str,
    cx: float,
    cy: float,
    sx: float,
    sy: float,
    z0: float,
    z1: float,
    yaw: float = 0.0,
) -> _Part:
    return _Part(kind, _rect_polygon(cx, cy, sx, sy, yaw), z0, z1)


def _disc(
    kind: str, cx: float, cy: float, r: float, z0: float, z1: float, sides: int = CIRCLE_SIDES
) -> _Part:
    return _Part(kind, _circle_polygon(cx, cy, r, sides), z0, z1)


def _placed(parts: Iterable[_Part], cx: float, cy: float, yaw: float) -> list[_Part]:
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, s], [-s, c]])
    return [_Part(p.kind, p.polygon @ rot + [cx, cy], p.z0, p.z1) for p in parts]


def _extent(parts: Iterable[_Part]) -> tuple[float, float, float, float]:
    pts = np.concatenate([p.polygon for p in parts])
    return (
        float(pts[:, 0].min()),
        float(pts[:, 1].min()),
        float(pts[:, 0].max()),
        float(pts[:, 1].max()),
    )


# ---------------------------------------------------------------------------------------------
# Furniture builders: a list of parts in the piece frame (origin at the centre of its
# footprint, front towards +y), the traits it shows, and whether it stands against a wall.


def _table(
    rng: np.random.Generator, w: float, d: float, h: float, kind: str = "table"
) -> list[_Part]:
    top = 0.04
    leg = 0.05
    parts = [_box(kind, 0, 0, w, d, h - top, h)]
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts.append(
                _box(
                    kind + "-leg", sx * (w / 2 - 0.06), sy * (d / 2 - 0.06), leg, leg, 0.0, h - top
                )
            )
    return parts


def _chair(cx: float, cy: float, yaw: float) -> list[_Part]:
    """A chair facing +y in its frame (seat on four legs, backrest at -y), placed at cx, cy."""
    parts = [_box("chair", 0, 0, 0.44, 0.44, 0.42, 0.46)]
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts.append(_box("chair-leg", sx * 0.19, sy * 0.19, 0.03, 0.03, 0.0, 0.42))
    parts.append(_box("chair", 0, -0.195, 0.44, 0.05, 0.46, 0.9))
    return _placed(parts, cx, cy, yaw)


def _dining_set(rng: np.random.Generator) -> _Group:
    w, d = rng.uniform(1.2, 2.0), rng.uniform(0.75, 1.0)
    parts = _table(rng, w, d, rng.uniform(0.72, 0.76))
    per_side = max(1, int(w // 0.6))
    for side in (-1, 1):
        for k in range(per_side):
            if rng.random() < 0.2:
                continue  # a chair pushed away
            x = (k + 0.5) * w / per_side - w / 2
            parts += _chair(x, side * (d / 2 + 0.2), 0.0 if side < 0 else math.pi)
    if rng.random() < 0.5:
        for side in (-1, 1):
            parts += _chair(side * (w / 2 + 0.2), 0.0, -math.pi / 2 if side < 0 else math.pi / 2)
    return parts, ("free-standing", "legs")


def _round_table(rng: np.random.Generator) -> _Group:
    r = rng.uniform(0.4, 0.6)
    h = rng.uniform(0.72, 0.76)
    parts = [
        _disc("round-table", 0, 0, r, h - 0.04, h),
        _disc("round-table-leg", 0, 0, 0.05, 0.03, h - 0.04, 8),
        _disc("round-table-leg", 0, 0, 0.25, 0.0, 0.03),
    ]
    n = int(rng.integers(2, 5))
    start = rng.uniform(0, 2 * math.pi)
    for k in range(n):
        a = start + k * 2 * math.pi / n + rng.uniform(-0.2, 0.2)
        dist = r + 0.2
        # the chair's front (+y) faces the table's centre
        parts += _chair(dist * math.cos(a), dist * math.sin(a), a + math.pi / 2)
    return parts, ("free-standing", "round", "legs")


def _sofa(w: float, d: float, kind: str = "sofa") -> list[_Part]:
    return [
        _box(kind, 0, 0.1, w, d - 0.2, 0.0, 0.45),
        _box(kind, 0, -d / 2 + 0.1, w, 0.2, 0.0, 0.85),
    ]


def _sofa_group(rng: np.random.Generator) -> _Group:
    w, d = rng.uniform(1.6, 2.2), rng.uniform(0.85, 0.95)
    parts = _sofa(w, d)
    tw, td = rng.uniform(0.8, 1.2), rng.uniform(0.45, 0.6)
    parts += [
        _Part(
            p.kind.replace("table", "coffee-table"),
            p.polygon + np.array([0, d / 2 + 0.45 + td / 2]),
            p.z0,
            p.z1,
        )
        for p in _table(rng, tw, td, 0.42)
    ]
    if rng.random() < 0.6:
        side = 1 if rng.random() < 0.5 else -1
        arm = _placed(
            _sofa(0.8, 0.8, "armchair"),
            side * (w / 2 + 0.55),
            d / 2 + 0.45 + td / 2,
            side * math.pi / 2,
        )
        parts += arm
    return parts, ("free-standing", "legs")


def _island(rng: np.random.Generator) -> _Group:
    w, d = rng.uniform(1.2, 2.4), rng.uniform(0.6, 1.0)
    return [_box("island", 0, 0, w, d, 0.0, 0.9)], ("free-standing",)


def _counter(rng: np.random.Generator) -> _Group:
    w, d = rng.uniform(2.0, 4.0), rng.uniform(0.6, 0.9)
    return [_box("counter", 0, 0, w, d, 0.0, rng.uniform(1.0, 1.15))], ("free-standing",)


def _bed(rng: np.random.Generator) -> _Group:
    w, d = rng.uniform(1.4, 1.8), rng.uniform(1.95, 2.1)
    parts = [
        _box("bed", 0, 0.04, w, d - 0.08, 0.0, 0.55),
        _box("bed", 0, -d / 2 + 0.04, w, 0.08, 0.0, 1.0),
    ]
    return parts, ("free-standing",)


def _plant(rng: np.random.Generator) -> _Group:
    pot = rng.uniform(0.15, 0.22)
    return [
        _disc("plant", 0, 0, pot, 0.0, 0.4, 12),
        _disc("plant", 0, 0, rng.uniform(0.3, 0.45), 0.45, rng.uniform(1.0, 1.6), 10),
    ], ("round",)


def _clutter(rng: np.random.Generator) -> _Group:
    """One to three small objects: boxes and bins, some below max_climb (seen, not blocking)."""
    parts = []
    for _ in range(int(rng.integers(1, 4))):
        x, y = rng.uniform(-0.35, 0.35, 2)
        if rng.random() < 0.5:
            parts.append(
                _box(
                    "clutter",
                    x,
                    y,
                    rng.uniform(0.2, 0.5),
                    rng.uniform(0.2, 0.5),
                    0.0,
                    rng.uniform(0.1, 0.6),
                    rng.uniform(0, math.pi),
                )
            )
        else:
            parts.append(
                _disc("clutter", x, y, rng.uniform(0.1, 0.22), 0.0, rng.uniform(0.3, 0.9), 12)
            )
    round_ = any(len(p.polygon) > 4 for p in parts)
    return parts, ("clutter", "round") if round_ else ("clutter",)


def _pillar_parts(rng: np.random.Generator, height: float) -> _Group:
    if rng.random() < 0.6:
        return [_disc("pillar", 0, 0, rng.uniform(0.15, 0.3), 0.0, height)], ("pillars", "round")
    side = rng.uniform(0.3, 0.5)
    return [_box("pillar", 0, 0, side, side, 0.0, height)], ("pillars",)


def _against_wall_piece(kind: str) -> Callable[[np.random.Generator], _Group]:
    def build(rng: np.random.Generator) -> _Group:
        w, d, h = {
            "shelf": ((0.6, 1.2), (0.3, 0.45), (1.8, 2.2)),
            "wardrobe": ((0.9, 1.8), (0.55, 0.65), (1.9, 2.2)),
            "cabinet": ((0.6, 1.6), (0.4, 0.6), (0.4, 0.9)),
            "kitchen-counter": ((1.8, 3.0), (0.6, 0.62), (0.88, 0.92)),
        }[kind]
        return [_box(kind, 0, 0, rng.uniform(*w), rng.uniform(*d), 0.0, rng.uniform(*h))], ()

    return build


def _desk(rng: np.random.Generator) -> _Group:
    w, d = rng.uniform(1.2, 1.6), rng.uniform(0.6, 0.8)
    parts = _table(rng, w, d, 0.74, kind="desk")
    parts += _chair(rng.uniform(-0.2, 0.2), d / 2 + 0.3, math.pi + rng.uniform(-0.6, 0.6))
    return parts, ("legs",)


def _cubicle_pod(
    rng: np.random.Generator, desks_across: int, w: float, d: float, panel: float
) -> list[_Part]:
    """Back-to-back desks (2 x desks_across) on legs with partitions and a chair each."""
    parts = []
    span = desks_across * w
    parts.append(_box("partition", 0, 0, span, 0.05, 0.0, panel))
    for k in range(desks_across + 1):
        parts.append(_box("partition", -span / 2 + k * w, 0, 0.05, 2 * d, 0.0, panel))
    for side in (-1, 1):
        for k in range(desks_across):
            x = -span / 2 + (k + 0.5) * w
            for p in _table(rng, w - 0.08, d - 0.06, 0.74, kind="desk"):
                parts.append(
                    _Part(p.kind, p.polygon + np.array([x, side * (d / 2 + 0.03)]), p.z0, p.z1)
                )
            yaw = (0.0 if side < 0 else math.pi) + math.pi + rng.uniform(-0.5, 0.5)
            parts += _chair(x + rng.uniform(-0.15, 0.15), side * (d + 0.3), yaw)
    return parts


FREE_STANDING = {
    "dining-set": _dining_set,
    "round-table": _round_table,
    "sofa-group": _sofa_group,
    "island": _island,
    "counter": _counter,
    "plant": _plant,
}
AGAINST_WALL = {
    "shelf": _against_wall_piece("shelf"),
    "wardrobe": _against_wall_piece("wardrobe"),
    "cabinet": _against_wall_piece("cabinet"),
    "kitchen-counter": _against_wall_piece("kitchen-counter"),
    "desk": _desk,
    "bed": _bed,
}
# What each kind of space tries: (piece, weight); the number of tries grows with its area.
MENUS = {
    "living": (
        ("sofa-group", 3),
        ("round-table", 1),
        ("shelf", 2),
        ("cabinet", 1),
        ("plant", 2),
        ("dining-set", 1),
    ),
    "kitchen": (("island", 3), ("dining-set", 2), ("kitchen-counter", 3), ("plant", 1)),
    "bedroom": (("bed", 4), ("wardrobe", 2), ("cabinet", 1), ("desk", 1), ("plant", 1)),
    "office": (("desk", 4), ("shelf", 2), ("cabinet", 1), ("round-table", 1), ("plant", 1)),
    "meeting": (("dining-set", 4), ("cabinet", 1), ("plant", 1)),
    "corridor": (("plant", 2), ("cabinet", 1)),
    "hall": (("round-table", 4), ("sofa-group", 3), ("counter", 1), ("plant", 3), ("island", 1)),
    "open-office": (("plant", 2), ("cabinet", 1), ("round-table", 1)),
}
AREA_PER_PIECE = {"corridor": 12.0, "hall": 9.0}
DEFAULT_AREA_PER_PIECE = 5.0


# ---------------------------------------------------------------------------------------------
# The plan raster and its placement check


class _PlanRaster:
    """Blocked cells of a plan at PLAN_RESOLUTION (row 0 = smallest y), a keep-out mask for
    furniture (doorway clearances), and the placement check of the module docstring."""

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
        self.fill(_rect_to_polygon(r), target)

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


# ---------------------------------------------------------------------------------------------
# Plan builders: walls (Rects), openings and spaces in the plan frame


_Band = tuple[float, str, tuple[float, float] | None]
"""(depth, kind, room side range or None) of a band of ``_band_building``."""
_Span = tuple[float, float, str, tuple[float, float] | None]
"""(y0, y1, kind, room side range or None): where ``_band_building`` put a band."""


@dataclass
class _Draft:
    size: tuple[float, float]
    walls: list  # Rect
    openings: list  # Opening
    spaces: list  # (kind, Rect)
    traits: set
    extra_solids: list  # Solid (cores, chamfers) that are not wall Rects


def _mm(v: float) -> float:
    return round(float(v), 3)


def _lengths(rng: np.random.Generator, total: float, lo: float, hi: float) -> list[float]:
    """Lengths in about [lo, hi] that sum to ``total`` (one wall thickness between them)."""
    t = WALL_THICKNESS
    n = max(1, round(float((total + t) / (rng.uniform(lo, hi) + t))))
    free = total - (n - 1) * t
    raw = rng.uniform(0.85, 1.15, n)
    parts = [_mm(x) for x in raw / raw.sum() * free]
    parts[-1] = _mm(free - sum(parts[:-1]))
    return parts


def _cut_run(run: Rect, gaps: Iterable[tuple[float, float]]) -> list[Rect]:
    """The pieces of a straight wall left when the (lo, hi) gaps along it are cut out."""
    along_x = run.x_size >= run.y_size
    lo, hi = (run.x0, run.x1) if along_x else (run.y0, run.y1)
    pieces: list[Rect] = []
    start = lo
    for g0, g1 in [*sorted(gaps), (hi, hi)]:
        g0, g1 = min(max(g0, lo), hi), max(min(g1, hi), lo)
        if g0 - start > 1e-6:
            pieces.append(
                Rect(start, run.y0, g0, run.y1) if along_x else Rect(run.x0, start, run.x1, g0)
            )
        start = max(start, g1)
    return pieces


def _door_gap(
    rng: np.random.Generator, lo: float, hi: float, width: float | None = None
) -> tuple[float, float] | None:
    room = hi - lo - 2 * DOOR_MARGIN
    width = _mm(rng.uniform(*DOOR_WIDTH) if width is None else width)
    if room < width:
        return None
    start = _mm(lo + DOOR_MARGIN + rng.random() * (room - width))
    return start, _mm(start + width)


def _band_building(
    rng: np.random.Generator, width: float, bands: list[_Band]
) -> tuple[_Draft, list[_Span], list[list[tuple[str, Rect]]]]:
    """Bands stacked along y (each (depth, kind, room side range or None)) between outer
    walls; room bands are cut into rooms along x. Walls between bands get doors later."""
    t = WALL_THICKNESS
    y = t
    spans: list[_Span] = []
    for depth, kind, sides in bands:
        spans.append((_mm(y), _mm(y + depth), kind, sides))
        y += depth + t
    size = (_mm(width), _mm(y))
    walls = [
        Rect(0.0, 0.0, size[0], t),
        Rect(0.0, _mm(size[1] - t), size[0], size[1]),
        Rect(0.0, t, t, _mm(size[1] - t)),
        Rect(_mm(size[0] - t), t, size[0], _mm(size[1] - t)),
    ]
    spaces: list[tuple[str, Rect]] = []
    by_band: list[list[tuple[str, Rect]]] = []
    for y0, y1, kind, sides in spans:
        band: list[tuple[str, Rect]]
        if sides is None:
            band = [(kind, Rect(t, y0, _mm(size[0] - t), y1))]
        else:
            band, x = [], t
            for length in _lengths(rng, size[0] - 2 * t, *sides):
                band.append((kind, Rect(_mm(x), y0, _mm(x + length), y1)))
                x += length + t
            walls += [Rect(a.x1, y0, b.x0, y1) for (_, a), (_, b) in pairwise(band)]
        spaces += band
        by_band.append(band)
    return _Draft(size, walls, [], spaces, set(), []), spans, by_band


def _band_wall_with_doors(
    rng: np.random.Generator,
    draft: _Draft,
    y_lo: float,
    y_hi: float,
    spans: Iterable[tuple[float, float]],
    *,
    wide: bool = False,
    remove: bool = False,
) -> None:
    """The wall between two bands (y_lo..y_hi) with one doorway (or wide opening) in each
    (x0, x1) span, or no wall at all (``remove``: one open plan)."""
    t = WALL_THICKNESS
    run = Rect(t, y_lo, _mm(draft.size[0] - t), y_hi)
    if remove:
        draft.openings.append(Opening((run.center[0], run.center[1]), run.x_size, True, True))
        draft.traits.add("open-plan")
        return
    gaps = []
    for x0, x1 in spans:
        if wide:
            gap = _door_gap(rng, x0, x1, rng.uniform(1.5, max(1.5, (x1 - x0) * 0.7)))
        else:
            gap = _door_gap(rng, x0, x1)
        if gap is None:
            gap = _door_gap(rng, x0, x1, DOOR_WIDTH[0])
        if gap is not None:
            gaps.append(gap)
            draft.openings.append(
                Opening(((gap[0] + gap[1]) / 2, (y_lo + y_hi) / 2), gap[1] - gap[0], True, wide)
            )
    draft.walls += _cut_run(run, gaps)


def _office_draft(rng: np.random.Generator) -> _Draft:
    width = rng.uniform(16.0, 30.0)
    corridor: _Band = (rng.uniform(1.5, 2.2), "corridor", None)
    offices: _Band = (rng.uniform(3.0, 4.5), "office", (2.6, 4.0))
    far: _Band
    other = rng.random()
    if other < 0.5:
        far = (rng.uniform(6.0, 10.0), "open-office", None)
    else:
        far = (rng.uniform(3.0, 4.5), "office", (2.6, 4.0))
    draft, spans, by_band = _band_building(rng, width, [offices, corridor, far])
    draft.traits.add("office-rows")
    _band_wall_with_doors(rng, draft, spans[0][1], spans[1][0], _x_spans(by_band[0]))
    if far[1] == "open-office":
        _band_wall_with_doors(
            rng,
            draft,
            spans[1][1],
            spans[2][0],
            _segments(rng, draft.size[0]),
            wide=True,
            remove=rng.random() < 0.4,
        )
        draft.traits.add("open-plan")
    else:
        _band_wall_with_doors(rng, draft, spans[1][1], spans[2][0], _x_spans(by_band[2]))
    # some offices become meeting rooms
    draft.spaces = [
        ("meeting", r)
        if k == "office" and r.x_size * r.y_size > 13 and rng.random() < 0.5
        else (k, r)
        for k, r in draft.spaces
    ]
    return draft


def _x_spans(band: Iterable[tuple[str, Rect]]) -> list[tuple[float, float]]:
    return [(r.x0, r.x1) for _, r in band]


def _segments(rng: np.random.Generator, width: float) -> list[tuple[float, float]]:
    """Two to four equal stretches along x, one wide opening in each."""
    n = int(rng.integers(2, 5))
    edges = np.linspace(WALL_THICKNESS, width - WALL_THICKNESS, n + 1)
    return [(_mm(a), _mm(b)) for a, b in pairwise(edges)]


def _hall_draft(rng: np.random.Generator) -> _Draft:
    width = rng.uniform(12.0, 26.0)
    hall: _Band = (rng.uniform(8.0, 15.0), "hall", None)
    bands = [hall]
    side = rng.random() < 0.6
    if side:
        bands.append((rng.uniform(3.0, 4.5), "office", (3.0, 5.0)))
    draft, spans, by_band = _band_building(rng, width, bands)
    draft.traits.add("hall")
    if side:
        _band_wall_with_doors(
            rng, draft, spans[0][1], spans[1][0], _x_spans(by_band[1]), wide=rng.random() < 0.3
        )
    hall_rect = draft.spaces[0][1]
    if rng.random() < 0.5:
        # a solid core in a lower corner: the hall becomes L-shaped
        cw = _mm(hall_rect.x_size * rng.uniform(0.25, 0.4))
        ch = _mm(hall_rect.y_size * rng.uniform(0.3, 0.45))
        left = rng.random() < 0.5
        x0 = hall_rect.x0 if left else _mm(hall_rect.x1 - cw)
        core = Rect(x0, hall_rect.y0, _mm(x0 + cw), _mm(hall_rect.y0 + ch))
        draft.walls.append(core)
        draft.traits.add("l-shape")
    return draft


def _shared_wall(a: Rect, b: Rect) -> Rect | None:
    t = WALL_THICKNESS
    y_lo, y_hi = max(a.y0, b.y0), min(a.y1, b.y1)
    x_lo, x_hi = max(a.x0, b.x0), min(a.x1, b.x1)
    if y_hi - y_lo > 1e-6:
        for left, right in ((a, b), (b, a)):
            if abs(right.x0 - left.x1 - t) < 1e-6:
                return Rect(left.x1, y_lo, right.x0, y_hi)
    if x_hi - x_lo > 1e-6:
        for low, high in ((a, b), (b, a)):
            if abs(high.y0 - low.y1 - t) < 1e-6:
                return Rect(x_lo, low.y1, x_hi, high.y0)
    return None


def _apartment_draft(rng: np.random.Generator) -> _Draft:
    base = procedural_layout(1_000_000_000 + int(rng.integers(1_000_000_000)))
    walls = list(base.walls)
    openings = []
    for d in base.doors:
        o = d.opening
        openings.append(Opening(o.center, d.width, d.runs_along_x))
    rooms = list(base.rooms)
    order = np.argsort([-(r.x_size * r.y_size) for r in rooms], kind="stable")
    kinds = ["bedroom"] * len(rooms)
    names = ["living", "kitchen", "bedroom", "office", "bedroom", "living"]
    for rank, index in enumerate(order):
        kinds[index] = names[rank % len(names)] if rank < 2 else str(rng.choice(names[2:]))
    spaces = list(zip(kinds, rooms, strict=True))
    if base.corridor is not None:
        spaces.append(("corridor", base.corridor))
    traits = set()
    # wide openings between neighbouring rooms: open plan, L- and T-shaped spaces
    pairs = [
        (i, j, w)
        for i in range(len(rooms))
        for j in range(i + 1, len(rooms))
        if (w := _shared_wall(rooms[i], rooms[j])) is not None and max(w.x_size, w.y_size) >= 1.9
    ]
    if pairs:
        for k in rng.permutation(len(pairs))[: int(rng.integers(1, 3))]:
            i, j, wall = pairs[int(k)]
            along_x = wall.x_size > wall.y_size
            lo, hi = (wall.x0, wall.x1) if along_x else (wall.y0, wall.y1)
            gap = _door_gap(rng, lo, hi, rng.uniform(1.5, hi - lo - 2 * DOOR_MARGIN))
            if gap is None:
                continue
            cut = []
            for piece in walls:
                # a piece of this wall: the same cross-section, overlapping the gap
                if along_x:
                    mine = (
                        abs(piece.y0 - wall.y0) < 1e-6
                        and abs(piece.y1 - wall.y1) < 1e-6
                        and piece.x_size > piece.y_size
                        and min(piece.x1, gap[1]) > max(piece.x0, gap[0])
                    )
                else:
                    mine = (
                        abs(piece.x0 - wall.x0) < 1e-6
                        and abs(piece.x1 - wall.x1) < 1e-6
                        and piece.y_size > piece.x_size
                        and min(piece.y1, gap[1]) > max(piece.y0, gap[0])
                    )
                cut += _cut_run(piece, [gap]) if mine else [piece]
            walls = cut
            mid = (gap[0] + gap[1]) / 2
            center = (mid, wall.center[1]) if along_x else (wall.center[0], mid)
            openings.append(Opening(center, gap[1] - gap[0], along_x, True))
            traits.add("open-plan")
            a, b = rooms[i], rooms[j]
            # the union is a rectangle only when both rooms span the same stretch of the wall
            same = (
                (abs(a.x0 - b.x0) < 0.2 and abs(a.x1 - b.x1) < 0.2)
                if along_x
                else (abs(a.y0 - b.y0) < 0.2 and abs(a.y1 - b.y1) < 0.2)
            )
            if not same:
                traits.add("l-shape")
    return _Draft(base.size, walls, openings, spaces, traits, [])


def _chamfers(rng: np.random.Generator, draft: _Draft, raster: _PlanRaster, height: float) -> None:
    """Slanted walls: triangular prisms across some room corners away from openings."""
    for kind, room in draft.spaces:
        if kind == "corridor" or min(room.x_size, room.y_size) < 3.0 or rng.random() > 0.35:
            continue
        c = rng.uniform(0.8, min(2.0, min(room.x_size, room.y_size) / 3))
        corner = int(rng.integers(4))
        x = room.x0 if corner in (0, 3) else room.x1
        y = room.y0 if corner in (0, 1) else room.y1
        sx = 1 if corner in (0, 3) else -1
        sy = 1 if corner in (0, 1) else -1
        tri = np.array([[x, y], [x + sx * c, y], [x, y + sy * c]])
        if sx * sy < 0:
            tri = tri[::-1]
        if raster.try_place([tri], gap=0.0):
            draft.extra_solids.append(Solid("wall", _as_tuple(tri), 0.0, height))
            draft.traits.add("slanted-walls")


def _as_tuple(polygon: npt.ArrayLike) -> tuple[tuple[float, float], ...]:
    return tuple((_mm(x), _mm(y)) for x, y in np.asarray(polygon))


# ---------------------------------------------------------------------------------------------
# Furnishing


def _place_group(
    rng: np.random.Generator,
    raster: _PlanRaster,
    room: Rect,
    parts: list[_Part],
    against_wall: bool,
) -> tuple[list[_Part] | None, float]:
    """Place a group in the room (free-standing at any angle, or its back to a wall); the
    placed parts or None."""
    x0, y0, x1, _ = _extent(parts)
    w = x1 - x0
    for _ in range(PLACEMENT_ATTEMPTS):
        if against_wall:
            side = int(rng.integers(4))
            along = room.x_size if side < 2 else room.y_size
            if along < w + 0.1:
                continue
            s = rng.uniform(w / 2 + 0.05, along - w / 2 - 0.05)
            off = -y0 + 0.03  # the back of the group 3 cm off the wall
            if side == 0:
                cx, cy, yaw = room.x0 + s, room.y0 + off, 0.0
            elif side == 1:
                cx, cy, yaw = room.x1 - s, room.y1 - off, math.pi
            elif side == 2:
                cx, cy, yaw = room.x0 + off, room.y1 - s, -math.pi / 2
            else:
                cx, cy, yaw = room.x1 - off, room.y0 + s, math.pi / 2
            # the group's centre is at its frame origin shifted by the extent's centre along x
            placed = _placed(parts, cx, cy, yaw)
            shift = np.array([-(x0 + x1) / 2, 0.0]) @ np.array(
                [[math.cos(yaw), math.sin(yaw)], [-math.sin(yaw), math.cos(yaw)]]
            )
            placed = [_Part(p.kind, p.polygon + shift, p.z0, p.z1) for p in placed]
        else:
            yaw = (
                rng.uniform(0, 2 * math.pi)
                if rng.random() < 0.6
                else int(rng.integers(4)) * math.pi / 2
            )
            cx = rng.uniform(room.x0 + 0.3, room.x1 - 0.3)
            cy = rng.uniform(room.y0 + 0.3, room.y1 - 0.3)
            placed = _placed(parts, cx, cy, yaw)
        if raster.try_place([p.polygon for p in placed], gap=0.0 if against_wall else PIECE_GAP):
            return placed, yaw
    return None, 0.0


def _furnish(
    rng: np.random.Generator, draft: _Draft, raster: _PlanRaster, solids: list[Solid], height: float
) -> None:
    for kind, room in draft.spaces:
        if kind == "hall":
            _pillars(rng, draft, raster, room, solids, height)
        if kind == "open-office":
            _cubicles(rng, draft, raster, room, solids)
        menu = MENUS[kind]
        names = [m[0] for m in menu]
        weights = np.array([m[1] for m in menu], dtype=np.float64)
        area = room.x_size * room.y_size
        tries = max(1, round(float(area / AREA_PER_PIECE.get(kind, DEFAULT_AREA_PER_PIECE))))
        for _ in range(tries):
            name = names[int(rng.choice(len(names), p=weights / weights.sum()))]
            wall = name in AGAINST_WALL
            parts, traits = (AGAINST_WALL if wall else FREE_STANDING)[name](rng)
            placed, yaw = _place_group(rng, raster, room, parts, wall)
            if placed is None:
                continue
            _record(draft, solids, placed, traits, yaw)
        for _ in range(int(rng.integers(0, 3)) if kind != "corridor" else int(rng.integers(0, 2))):
            parts, traits = _clutter(rng)
            placed, yaw = _place_group(rng, raster, room, parts, False)
            if placed is not None:
                _record(draft, solids, placed, traits, yaw)


def _record(
    draft: _Draft,
    solids: list[Solid],
    placed: Iterable[_Part],
    traits: Iterable[str],
    yaw: float,
) -> None:
    for p in placed:
        solids.append(Solid(p.kind, _as_tuple(p.polygon), _mm(p.z0), _mm(p.z1)))
    draft.traits.update(traits)
    if abs(math.sin(2 * yaw)) > 0.05:
        draft.traits.add("rotated")


def _pillars(
    rng: np.random.Generator,
    draft: _Draft,
    raster: _PlanRaster,
    hall: Rect,
    solids: list[Solid],
    height: float,
) -> None:
    sx, sy = rng.uniform(3.5, 6.0, 2)
    parts, traits = _pillar_parts(rng, height)
    xs = np.arange(hall.x0 + rng.uniform(1.5, sx), hall.x1 - 1.2, sx)
    ys = np.arange(hall.y0 + rng.uniform(1.5, sy), hall.y1 - 1.2, sy)
    for x in xs:
        for y in ys:
            placed = _placed(parts, float(x), float(y), 0.0)
            if raster.try_place([p.polygon for p in placed], gap=0.3):
                _record(draft, solids, placed, traits, 0.0)


def _cubicles(
    rng: np.random.Generator, draft: _Draft, raster: _PlanRaster, area: Rect, solids: list[Solid]
) -> None:
    w, d = rng.uniform(1.3, 1.6), rng.uniform(0.65, 0.8)
    across = int(rng.integers(2, 4))
    panel = rng.uniform(1.1, 1.6)
    pod = _cubicle_pod(rng, across, w, d, panel)
    x0, y0, x1, y1 = _extent(pod)
    aisle = rng.uniform(1.1, 1.6)
    placed_any = False
    for cy in np.arange(area.y0 + 1.2 - y0, area.y1 - 1.0 - y1, (y1 - y0) + aisle):
        for cx in np.arange(area.x0 + 1.0 - x0, area.x1 - 1.0 - x1, (x1 - x0) + aisle):
            placed = _placed(pod, float(cx), float(cy), 0.0)
            if raster.try_place([p.polygon for p in placed]):
                _record(draft, solids, placed, ("legs",), 0.0)
                placed_any = True
    if placed_any:
        draft.traits.add("cubicles")


# ---------------------------------------------------------------------------------------------
# SLAM-like occupancy maps


def _slam_state(rng: np.random.Generator, draft: _Draft) -> tuple[np.ndarray, set[str]]:
    """The draft drawn as a SLAM map: int8 [H, W] (row 0 = smallest y) with its traits."""
    from scipy import ndimage

    m = SLAM_MARGIN
    raster = _PlanRaster(-m, -m, draft.size[0] + m, draft.size[1] + m)
    for wall in draft.walls:
        raster.fill_rect(wall)
    inside = np.zeros(raster.shape, dtype=bool)
    footprint = raster.mask(_rect_to_polygon(Rect(0.0, 0.0, *draft.size)))
    if footprint is None:
        raise RuntimeError("a SLAM plan's raster does not cover its own footprint")
    rs, cs, ins = footprint
    inside[rs, cs] = ins
    for o in draft.openings:
        _keepout(raster, o)
    traits = {"slam"}
    drawn_unknown = np.zeros(raster.shape, dtype=bool)
    walls = raster.blocked.copy()

    # furniture as a laser sees it: leg dots, clutter specks, thin streaks, unknown blobs
    for _, room in draft.spaces:
        area = room.x_size * room.y_size
        for _ in range(int(rng.integers(1, 4)) + int(area / SLAM_AREA_PER_TRACE)):
            what = rng.random()
            cx, cy = (
                rng.uniform(room.x0 + 0.4, room.x1 - 0.4),
                rng.uniform(room.y0 + 0.4, room.y1 - 0.4),
            )
            yaw = rng.uniform(0, math.pi)
            if what < 0.3:  # a table and its chairs: leg dots
                w, d = rng.uniform(0.8, 1.8), rng.uniform(0.6, 1.0)
                legs = [[sx * w / 2, sy * d / 2] for sx in (-1, 1) for sy in (-1, 1)]
                for k in range(int(rng.integers(0, 5))):
                    side = 1 if k % 2 else -1
                    x = rng.uniform(-w / 2, w / 2)
                    legs += [
                        [x + lx, side * (d / 2 + 0.25) + ly]
                        for lx in (-0.2, 0.2)
                        for ly in (-0.2, 0.2)
                    ]
                centers = [np.array([cx, cy]) + _rot(yaw) @ leg for leg in legs]
                polys = [_rect_polygon(lx, ly, 0.06, 0.06, yaw) for lx, ly in centers]
                if raster.try_place(polys, gap=0.0, respect_keepout=True):
                    traits.add("streaks")
            elif what < 0.45:  # a speck of clutter
                if raster.try_place([_circle_polygon(cx, cy, rng.uniform(0.05, 0.2), 8)], gap=0.0):
                    traits.add("streaks")
            elif what < 0.75:  # a thin occupied streak
                length = rng.uniform(0.5, 2.5)
                if raster.try_place([_rect_polygon(cx, cy, length, 0.05, yaw)], gap=0.0):
                    traits.add("streaks")
            else:  # an unknown blob (behind furniture, glass, clutter)
                r = rng.uniform(0.25, 0.7)
                blob = (_circle_polygon(0.0, 0.0, r, 10) * [1.0, rng.uniform(0.5, 1.0)]) @ _rot(
                    yaw
                ).T + [cx, cy]
                if raster.try_place([blob], gap=0.0):
                    traits.add("unknown")
                    placed_blob = raster.mask(blob)  # not None: try_place found it inside
                    if placed_blob is not None:
                        rs_, cs_, in_ = placed_blob
                        drawn_unknown[rs_, cs_] |= in_

    state = np.full(raster.shape, UNKNOWN, dtype=np.int8)
    state[inside] = FREE
    state[raster.blocked] = OCCUPIED
    state[drawn_unknown] = UNKNOWN

    # ragged walls: smooth noise grows walls up to 3 cells into free space, away from doorways,
    # and specks of noise lie near the walls
    field = ndimage.gaussian_filter(rng.standard_normal(raster.shape), 2.0)
    specks = rng.random(raster.shape)
    door_zones = np.zeros(raster.shape, dtype=bool)
    for o in draft.openings:
        zone = _opening_zone(o, DOOR_CLEARANCE + 0.2)
        m_ = raster.mask(zone)
        if m_ is not None:
            door_zones[m_[0], m_[1]] |= m_[2]
    parts_before = _large_parts(raster, state != FREE)
    for depth, speck_share in ((3, SLAM_SPECKS), (1, 0.0)):  # milder when the first cuts off
        near_wall = ndimage.binary_dilation(walls, iterations=depth) & (state == FREE)
        band = ndimage.binary_dilation(walls, iterations=10) & (state == FREE)
        grow = (
            (near_wall & (field > field.mean())) | (band & (specks < speck_share))
        ) & ~door_zones
        trial = state.copy()
        trial[grow] = OCCUPIED
        if _large_parts(raster, trial != FREE) <= parts_before:
            state = trial
            traits.add("ragged")
            break

    # gaps through inner walls, windows through outer walls with laser streaks outside
    for wall in draft.walls:
        if rng.random() > SLAM_GAP_PROBABILITY or max(wall.x_size, wall.y_size) < 1.0:
            continue
        along_x = wall.x_size >= wall.y_size
        lo, hi = (wall.x0, wall.x1) if along_x else (wall.y0, wall.y1)
        a = rng.uniform(lo + 0.2, hi - 0.5)
        b = a + rng.uniform(0.1, 0.3)
        outer = (
            (wall.y0 <= 0 or wall.y1 >= draft.size[1])
            if along_x
            else (wall.x0 <= 0 or wall.x1 >= draft.size[0])
        )
        gap = (
            Rect(a, wall.y0 - 0.05, b, wall.y1 + 0.05)
            if along_x
            else Rect(wall.x0 - 0.05, a, wall.x1 + 0.05, b)
        )
        m_ = raster.mask(_rect_to_polygon(gap))
        if m_ is None:
            continue
        sub = state[m_[0], m_[1]]
        sub[m_[2]] = FREE
        traits.add("gaps")
        if outer:
            c = np.array(gap.center)
            outward = (
                np.array([0.0, -1.0 if wall.y0 <= 0 else 1.0])
                if along_x
                else np.array([-1.0 if wall.x0 <= 0 else 1.0, 0.0])
            )
            for _ in range(int(rng.integers(2, 6))):
                ang = math.atan2(outward[1], outward[0]) + rng.uniform(-0.6, 0.6)
                length = rng.uniform(0.5, SLAM_MARGIN * 0.95)
                mid = c + 0.5 * length * np.array([math.cos(ang), math.sin(ang)])
                ray = raster.mask(_rect_polygon(mid[0], mid[1], length, 0.1, ang))
                if ray is not None:
                    sub = state[ray[0], ray[1]]
                    sub[ray[2] & (sub == UNKNOWN)] = FREE
    return state, traits


def _large_parts(raster: _PlanRaster, blocked: np.ndarray) -> int:
    """The number of parts of the robot's space of at least RAGGED_MIN_PART m^2."""
    from scipy import ndimage

    labels, _ = ndimage.label(raster.robot_space(blocked))
    sizes = np.bincount(labels.ravel())[1:] * PLAN_RESOLUTION**2
    return int((sizes >= RAGGED_MIN_PART).sum())


def _rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def _opening_zone(o: Opening, depth: float) -> np.ndarray:
    if o.along_x:
        return _rect_polygon(o.center[0], o.center[1], o.width, 2 * depth)
    return _rect_polygon(o.center[0], o.center[1], 2 * depth, o.width)


def _keepout(raster: _PlanRaster, o: Opening) -> None:
    raster.fill(_opening_zone(o, DOOR_CLEARANCE), "keepout")


# ---------------------------------------------------------------------------------------------
# The plan


def _family_draw(
    seed: int,
) -> tuple[str, np.random.Generator, tuple[np.random.SeedSequence, ...]]:
    """The family of building ``seed`` (the first draw of its layout generator), that generator
    (to draw the rest of the layout from) and the seed sequences of the furniture, the SLAM map
    and the turn."""
    layout_ss, *others = np.random.SeedSequence(int(seed)).spawn(4)
    pick = np.random.default_rng(layout_ss)
    family = FAMILIES[int(pick.choice(len(FAMILIES), p=FAMILY_WEIGHTS))]
    return family, pick, tuple(others)


def procedural_v2_family(seed: int) -> str:
    """The family of building ``seed`` (one of ``FAMILIES``) without building its plan: equal to
    ``procedural_v2_plan(seed).family``."""
    return _family_draw(seed)[0]


def procedural_v2_plan(seed: int) -> PlanV2:
    """The plan of building ``seed`` (deterministic). Cached: the same seed returns the same
    record (its SLAM ``state`` is read-only)."""
    return _cached_plan(int(seed))


def build_procedural_v2_plan(seed: int) -> PlanV2:
    """``procedural_v2_plan`` built afresh, around the cache."""
    family, pick, (furniture_ss, map_ss, turn_ss) = _family_draw(seed)
    base = family
    if family == "slam":
        base = SLAM_BASES[int(pick.choice(len(SLAM_BASES), p=SLAM_BASE_WEIGHTS))]
    draft = {"apartment": _apartment_draft, "office": _office_draft, "hall": _hall_draft}[base](
        pick
    )
    height = _mm(pick.uniform(*HALL_WALL_HEIGHT)) if base == "hall" else WALL_HEIGHT
    turn_rng = np.random.default_rng(turn_ss)
    turn = (
        float(turn_rng.uniform(0.0, math.pi / 2)) if turn_rng.random() < TURN_PROBABILITY else 0.0
    )

    solids: list[Solid] = []
    state = None
    if family == "slam":
        state, slam_traits = _slam_state(np.random.default_rng(map_ss), draft)
        state.flags.writeable = False  # the plan is cached and shared
        traits = set(draft.traits) | slam_traits
    else:
        raster = _PlanRaster(0.0, 0.0, *draft.size)
        for wall in draft.walls:
            raster.fill_rect(wall)
        for o in draft.openings:
            _keepout(raster, o)
        rng = np.random.default_rng(furniture_ss)
        _chamfers(rng, draft, raster, height)
        _furnish(rng, draft, raster, solids, height)
        solids = (
            [Solid("wall", _as_tuple(_rect_to_polygon(w)), 0.0, height) for w in draft.walls]
            + draft.extra_solids
            + solids
        )
        traits = set(draft.traits)
    if turn:
        traits.add("turned")
    return PlanV2(
        seed=int(seed),
        family=family,
        size=draft.size,
        wall_height=height,
        turn=turn,
        spaces=tuple(draft.spaces),
        openings=tuple(draft.openings),
        solids=tuple(solids),
        traits=tuple(t for t in TRAITS if t in traits),
        state=state,
    )


_cached_plan = lru_cache(maxsize=64)(build_procedural_v2_plan)


# ---------------------------------------------------------------------------------------------
# The mesh


def prism_mesh(polygon: np.ndarray, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed prism over a convex counter-clockwise polygon [K, 2], outward normals."""
    p = np.asarray(polygon, dtype=np.float64)
    k = len(p)
    vertices = np.concatenate(
        [np.column_stack([p, np.full(k, z0)]), np.column_stack([p, np.full(k, z1)])]
    )
    i = np.arange(1, k - 1)
    bottom = np.column_stack([np.zeros(k - 2, int), i + 1, i])
    top = np.column_stack([np.full(k - 2, k), k + i, k + i + 1])
    a = np.arange(k)
    b = (a + 1) % k
    sides = np.concatenate([np.column_stack([a, b, k + b]), np.column_stack([a, k + b, k + a])])
    return vertices, np.concatenate([bottom, top, sides])


def _quad(corners: np.ndarray, z: float, facing_up: bool) -> tuple[np.ndarray, np.ndarray]:
    v = np.column_stack([corners, np.full(4, z)])
    f = np.array([[0, 1, 2], [0, 2, 3]]) if facing_up else np.array([[0, 2, 1], [0, 3, 2]])
    return v, f


def plan_mesh(plan: PlanV2) -> tuple[np.ndarray, np.ndarray]:
    """Vertices float64 [N, 3] (world frame, rounded to mm) and faces int32 [M, 3]."""
    parts: list[tuple[np.ndarray, np.ndarray]] = []
    if plan.state is not None:
        from .rosmaps import occupancy_mesh

        m = SLAM_MARGIN
        image = plan.state[::-1]  # image row 0 is the top of the map
        v, f = occupancy_mesh(
            image, PLAN_RESOLUTION, lambda xy: plan.to_world(xy - m), plan.wall_height
        )
        parts.append((v, f))
        h, w = image.shape
        corners = plan.to_world(np.array([[0, 0], [w, 0], [w, h], [0, h]]) * PLAN_RESOLUTION - m)
        parts.append(_quad(corners, plan.ceiling_height, facing_up=False))
    else:
        sx, sy = plan.size
        corners = plan.to_world(np.array([[0, 0], [sx, 0], [sx, sy], [0, sy]], dtype=np.float64))
        parts.append(_quad(corners, 0.0, facing_up=True))
        parts.append(_quad(corners, plan.ceiling_height, facing_up=False))
        for s in plan.solids:
            v, f = prism_mesh(plan.to_world(np.array(s.polygon)), s.z0, s.z1)
            parts.append((v, f))
    vertices_parts: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    offset = 0
    for v, f in parts:
        vertices_parts.append(np.asarray(v, dtype=np.float64))
        faces.append(np.asarray(f, dtype=np.int64) + offset)
        offset += len(v)
    vertices = np.round(np.concatenate(vertices_parts), 3) + 0.0
    return vertices, np.concatenate(faces).astype(np.int32)


@lru_cache(maxsize=32)
def procedural_v2_scene(seed: int) -> Scene:
    """Building ``seed`` of generator v2 as a Scene (floor at z = 0, with its ceiling)."""
    vertices, faces = plan_mesh(procedural_v2_plan(seed))
    return Scene(
        vertices,
        faces,
        floor_height=0.0,
        scene_id=f"procedural-v2-{seed}",
        source=f"procedural-v2:{seed}",
        sha256=mesh_digest(vertices, faces),
        kind="procedural",
        source_files=(),
    )
