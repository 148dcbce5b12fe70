"""The v2 furniture catalogue: builders of pieces and groups as parts (convex prisms), and the
menus of what each kind of space holds.

A builder returns a list of parts in the piece frame (origin at the centre of its footprint,
front towards +y) and the traits it shows; ``AGAINST_WALL`` pieces stand with their backs to a
wall, ``FREE_STANDING`` ones anywhere at any angle.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from .geometry import circle_polygon, rect_polygon
from .records import CIRCLE_SIDES

Group = tuple[list["Part"], tuple[str, ...]]
"""A furniture builder's parts (piece frame) and the traits they show."""


@dataclass(frozen=True)
class Part:
    """A furniture part in its piece's frame (front towards +y)."""

    kind: str
    polygon: np.ndarray
    z0: float
    z1: float


def box(
    kind: str,
    cx: float,
    cy: float,
    sx: float,
    sy: float,
    z0: float,
    z1: float,
    yaw: float = 0.0,
) -> Part:
    """A box part: an sx by sy footprint centred at (cx, cy), turned by yaw, from z0 to z1."""
    return Part(kind, rect_polygon(cx, cy, sx, sy, yaw), z0, z1)


def disc(
    kind: str, cx: float, cy: float, r: float, z0: float, z1: float, sides: int = CIRCLE_SIDES
) -> Part:
    """A round part: a disc of radius r (a ``sides``-gon) centred at (cx, cy), from z0 to z1."""
    return Part(kind, circle_polygon(cx, cy, r, sides), z0, z1)


def place_parts(parts: Iterable[Part], cx: float, cy: float, yaw: float) -> list[Part]:
    """The parts turned by yaw (rad) about their frame's origin, then moved to (cx, cy)."""
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, s], [-s, c]])
    return [Part(p.kind, p.polygon @ rot + [cx, cy], p.z0, p.z1) for p in parts]


def parts_extent(parts: Iterable[Part]) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1): the bounding box of the parts' footprints."""
    pts = np.concatenate([p.polygon for p in parts])
    return (
        float(pts[:, 0].min()),
        float(pts[:, 1].min()),
        float(pts[:, 0].max()),
        float(pts[:, 1].max()),
    )


def _table(
    rng: np.random.Generator, w: float, d: float, h: float, kind: str = "table"
) -> list[Part]:
    top = 0.04
    leg = 0.05
    parts = [box(kind, 0, 0, w, d, h - top, h)]
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts.append(
                box(kind + "-leg", sx * (w / 2 - 0.06), sy * (d / 2 - 0.06), leg, leg, 0.0, h - top)
            )
    return parts


def _chair(cx: float, cy: float, yaw: float) -> list[Part]:
    """A chair facing +y in its frame (seat on four legs, backrest at -y), placed at cx, cy."""
    parts = [box("chair", 0, 0, 0.44, 0.44, 0.42, 0.46)]
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts.append(box("chair-leg", sx * 0.19, sy * 0.19, 0.03, 0.03, 0.0, 0.42))
    parts.append(box("chair", 0, -0.195, 0.44, 0.05, 0.46, 0.9))
    return place_parts(parts, cx, cy, yaw)


def _dining_set(rng: np.random.Generator) -> Group:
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


def _round_table(rng: np.random.Generator) -> Group:
    r = rng.uniform(0.4, 0.6)
    h = rng.uniform(0.72, 0.76)
    parts = [
        disc("round-table", 0, 0, r, h - 0.04, h),
        disc("round-table-leg", 0, 0, 0.05, 0.03, h - 0.04, 8),
        disc("round-table-leg", 0, 0, 0.25, 0.0, 0.03),
    ]
    n = int(rng.integers(2, 5))
    start = rng.uniform(0, 2 * math.pi)
    for k in range(n):
        a = start + k * 2 * math.pi / n + rng.uniform(-0.2, 0.2)
        dist = r + 0.2
        # the chair's front (+y) faces the table's centre
        parts += _chair(dist * math.cos(a), dist * math.sin(a), a + math.pi / 2)
    return parts, ("free-standing", "round", "legs")


def _sofa(w: float, d: float, kind: str = "sofa") -> list[Part]:
    return [
        box(kind, 0, 0.1, w, d - 0.2, 0.0, 0.45),
        box(kind, 0, -d / 2 + 0.1, w, 0.2, 0.0, 0.85),
    ]


def _sofa_group(rng: np.random.Generator) -> Group:
    w, d = rng.uniform(1.6, 2.2), rng.uniform(0.85, 0.95)
    parts = _sofa(w, d)
    tw, td = rng.uniform(0.8, 1.2), rng.uniform(0.45, 0.6)
    parts += [
        Part(
            p.kind.replace("table", "coffee-table"),
            p.polygon + np.array([0, d / 2 + 0.45 + td / 2]),
            p.z0,
            p.z1,
        )
        for p in _table(rng, tw, td, 0.42)
    ]
    if rng.random() < 0.6:
        side = 1 if rng.random() < 0.5 else -1
        arm = place_parts(
            _sofa(0.8, 0.8, "armchair"),
            side * (w / 2 + 0.55),
            d / 2 + 0.45 + td / 2,
            side * math.pi / 2,
        )
        parts += arm
    return parts, ("free-standing", "legs")


def _island(rng: np.random.Generator) -> Group:
    w, d = rng.uniform(1.2, 2.4), rng.uniform(0.6, 1.0)
    return [box("island", 0, 0, w, d, 0.0, 0.9)], ("free-standing",)


def _counter(rng: np.random.Generator) -> Group:
    w, d = rng.uniform(2.0, 4.0), rng.uniform(0.6, 0.9)
    return [box("counter", 0, 0, w, d, 0.0, rng.uniform(1.0, 1.15))], ("free-standing",)


def _bed(rng: np.random.Generator) -> Group:
    w, d = rng.uniform(1.4, 1.8), rng.uniform(1.95, 2.1)
    parts = [
        box("bed", 0, 0.04, w, d - 0.08, 0.0, 0.55),
        box("bed", 0, -d / 2 + 0.04, w, 0.08, 0.0, 1.0),
    ]
    return parts, ("free-standing",)


def _plant(rng: np.random.Generator) -> Group:
    pot = rng.uniform(0.15, 0.22)
    return [
        disc("plant", 0, 0, pot, 0.0, 0.4, 12),
        disc("plant", 0, 0, rng.uniform(0.3, 0.45), 0.45, rng.uniform(1.0, 1.6), 10),
    ], ("round",)


def clutter_group(rng: np.random.Generator) -> Group:
    """One to three small objects: boxes and bins, some below max_climb (seen, not blocking)."""
    parts = []
    for _ in range(int(rng.integers(1, 4))):
        x, y = rng.uniform(-0.35, 0.35, 2)
        if rng.random() < 0.5:
            parts.append(
                box(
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
                disc("clutter", x, y, rng.uniform(0.1, 0.22), 0.0, rng.uniform(0.3, 0.9), 12)
            )
    round_ = any(len(p.polygon) > 4 for p in parts)
    return parts, ("clutter", "round") if round_ else ("clutter",)


def pillar_parts(rng: np.random.Generator, height: float) -> Group:
    if rng.random() < 0.6:
        return [disc("pillar", 0, 0, rng.uniform(0.15, 0.3), 0.0, height)], ("pillars", "round")
    side = rng.uniform(0.3, 0.5)
    return [box("pillar", 0, 0, side, side, 0.0, height)], ("pillars",)


def _against_wall_piece(kind: str) -> Callable[[np.random.Generator], Group]:
    def build(rng: np.random.Generator) -> Group:
        w, d, h = {
            "shelf": ((0.6, 1.2), (0.3, 0.45), (1.8, 2.2)),
            "wardrobe": ((0.9, 1.8), (0.55, 0.65), (1.9, 2.2)),
            "cabinet": ((0.6, 1.6), (0.4, 0.6), (0.4, 0.9)),
            "kitchen-counter": ((1.8, 3.0), (0.6, 0.62), (0.88, 0.92)),
        }[kind]
        return [box(kind, 0, 0, rng.uniform(*w), rng.uniform(*d), 0.0, rng.uniform(*h))], ()

    return build


def _desk(rng: np.random.Generator) -> Group:
    w, d = rng.uniform(1.2, 1.6), rng.uniform(0.6, 0.8)
    parts = _table(rng, w, d, 0.74, kind="desk")
    parts += _chair(rng.uniform(-0.2, 0.2), d / 2 + 0.3, math.pi + rng.uniform(-0.6, 0.6))
    return parts, ("legs",)


def cubicle_pod(
    rng: np.random.Generator, desks_across: int, w: float, d: float, panel: float
) -> list[Part]:
    """Back-to-back desks (2 x desks_across) on legs with partitions and a chair each."""
    parts = []
    span = desks_across * w
    parts.append(box("partition", 0, 0, span, 0.05, 0.0, panel))
    for k in range(desks_across + 1):
        parts.append(box("partition", -span / 2 + k * w, 0, 0.05, 2 * d, 0.0, panel))
    for side in (-1, 1):
        for k in range(desks_across):
            x = -span / 2 + (k + 0.5) * w
            for p in _table(rng, w - 0.08, d - 0.06, 0.74, kind="desk"):
                parts.append(
                    Part(p.kind, p.polygon + np.array([x, side * (d / 2 + 0.03)]), p.z0, p.z1)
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
