"""Furnishing a v2 draft: slanted walls across room corners, furniture from each space's menu
(free-standing groups at any angle, pieces against walls), pillars in halls and cubicles in open
offices, each placed only where the raster's placement check allows."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from ..building_parts import Rect, mm
from .drafts import Draft
from .furniture import (
    AGAINST_WALL,
    AREA_PER_PIECE,
    DEFAULT_AREA_PER_PIECE,
    FREE_STANDING,
    MENUS,
    Part,
    clutter_group,
    cubicle_pod,
    parts_extent,
    pillar_parts,
    place_parts,
)
from .geometry import as_tuple
from .raster import PlanRaster
from .records import PIECE_GAP, PLACEMENT_ATTEMPTS, Solid


def add_chamfers(rng: np.random.Generator, draft: Draft, raster: PlanRaster, height: float) -> None:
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
            draft.extra_solids.append(Solid("wall", as_tuple(tri), 0.0, height))
            draft.traits.add("slanted-walls")


def _place_group(
    rng: np.random.Generator,
    raster: PlanRaster,
    room: Rect,
    parts: list[Part],
    against_wall: bool,
) -> tuple[list[Part] | None, float]:
    """Place a group in the room (free-standing at any angle, or its back to a wall); the
    placed parts or None."""
    x0, y0, x1, _ = parts_extent(parts)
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
            placed = place_parts(parts, cx, cy, yaw)
            shift = np.array([-(x0 + x1) / 2, 0.0]) @ np.array(
                [[math.cos(yaw), math.sin(yaw)], [-math.sin(yaw), math.cos(yaw)]]
            )
            placed = [Part(p.kind, p.polygon + shift, p.z0, p.z1) for p in placed]
        else:
            yaw = (
                rng.uniform(0, 2 * math.pi)
                if rng.random() < 0.6
                else int(rng.integers(4)) * math.pi / 2
            )
            cx = rng.uniform(room.x0 + 0.3, room.x1 - 0.3)
            cy = rng.uniform(room.y0 + 0.3, room.y1 - 0.3)
            placed = place_parts(parts, cx, cy, yaw)
        if raster.try_place([p.polygon for p in placed], gap=0.0 if against_wall else PIECE_GAP):
            return placed, yaw
    return None, 0.0


def furnish(
    rng: np.random.Generator, draft: Draft, raster: PlanRaster, solids: list[Solid], height: float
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
            parts, traits = clutter_group(rng)
            placed, yaw = _place_group(rng, raster, room, parts, False)
            if placed is not None:
                _record(draft, solids, placed, traits, yaw)


def _record(
    draft: Draft,
    solids: list[Solid],
    placed: Iterable[Part],
    traits: Iterable[str],
    yaw: float,
) -> None:
    for p in placed:
        solids.append(Solid(p.kind, as_tuple(p.polygon), mm(p.z0), mm(p.z1)))
    draft.traits.update(traits)
    if abs(math.sin(2 * yaw)) > 0.05:
        draft.traits.add("rotated")


def _pillars(
    rng: np.random.Generator,
    draft: Draft,
    raster: PlanRaster,
    hall: Rect,
    solids: list[Solid],
    height: float,
) -> None:
    sx, sy = rng.uniform(3.5, 6.0, 2)
    parts, traits = pillar_parts(rng, height)
    xs = np.arange(hall.x0 + rng.uniform(1.5, sx), hall.x1 - 1.2, sx)
    ys = np.arange(hall.y0 + rng.uniform(1.5, sy), hall.y1 - 1.2, sy)
    for x in xs:
        for y in ys:
            placed = place_parts(parts, float(x), float(y), 0.0)
            if raster.try_place([p.polygon for p in placed], gap=0.3):
                _record(draft, solids, placed, traits, 0.0)


def _cubicles(
    rng: np.random.Generator, draft: Draft, raster: PlanRaster, area: Rect, solids: list[Solid]
) -> None:
    w, d = rng.uniform(1.3, 1.6), rng.uniform(0.65, 0.8)
    across = int(rng.integers(2, 4))
    panel = rng.uniform(1.1, 1.6)
    pod = cubicle_pod(rng, across, w, d, panel)
    x0, y0, x1, y1 = parts_extent(pod)
    aisle = rng.uniform(1.1, 1.6)
    placed_any = False
    for cy in np.arange(area.y0 + 1.2 - y0, area.y1 - 1.0 - y1, (y1 - y0) + aisle):
        for cx in np.arange(area.x0 + 1.0 - x0, area.x1 - 1.0 - x1, (x1 - x0) + aisle):
            placed = place_parts(pod, float(cx), float(cy), 0.0)
            if raster.try_place([p.polygon for p in placed]):
                _record(draft, solids, placed, ("legs",), 0.0)
                placed_any = True
    if placed_any:
        draft.traits.add("cubicles")
