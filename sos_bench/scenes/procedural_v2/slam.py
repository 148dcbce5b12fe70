"""A v2 draft drawn as a SLAM occupancy map (the 'slam' family): ragged walls, gaps in walls,
windows with laser streaks into an unknown outside, furniture as leg dots and thin streaks,
unknown blobs."""

from __future__ import annotations

import math

import numpy as np

from ..building_parts import Rect
from .drafts import Draft
from .geometry import circle_polygon, rect_polygon, rotation
from .raster import PlanRaster, keep_out, opening_zone
from .records import (
    DOOR_CLEARANCE,
    FREE,
    OCCUPIED,
    PLAN_RESOLUTION,
    RAGGED_MIN_PART,
    SLAM_AREA_PER_TRACE,
    SLAM_GAP_PROBABILITY,
    SLAM_MARGIN,
    SLAM_SPECKS,
    UNKNOWN,
)


def slam_state(rng: np.random.Generator, draft: Draft) -> tuple[np.ndarray, set[str]]:
    """The draft drawn as a SLAM map: int8 [H, W] (row 0 = smallest y) with its traits."""
    from scipy import ndimage

    m = SLAM_MARGIN
    raster = PlanRaster(-m, -m, draft.size[0] + m, draft.size[1] + m)
    for wall in draft.walls:
        raster.fill_rect(wall)
    inside = np.zeros(raster.shape, dtype=bool)
    footprint = raster.mask(Rect(0.0, 0.0, *draft.size).corners)
    if footprint is None:
        raise RuntimeError("a SLAM plan's raster does not cover its own footprint")
    rs, cs, ins = footprint
    inside[rs, cs] = ins
    for o in draft.openings:
        keep_out(raster, o)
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
                centers = [np.array([cx, cy]) + rotation(yaw) @ leg for leg in legs]
                polys = [rect_polygon(lx, ly, 0.06, 0.06, yaw) for lx, ly in centers]
                if raster.try_place(polys, gap=0.0, respect_keepout=True):
                    traits.add("streaks")
            elif what < 0.45:  # a speck of clutter
                if raster.try_place([circle_polygon(cx, cy, rng.uniform(0.05, 0.2), 8)], gap=0.0):
                    traits.add("streaks")
            elif what < 0.75:  # a thin occupied streak
                length = rng.uniform(0.5, 2.5)
                if raster.try_place([rect_polygon(cx, cy, length, 0.05, yaw)], gap=0.0):
                    traits.add("streaks")
            else:  # an unknown blob (behind furniture, glass, clutter)
                r = rng.uniform(0.25, 0.7)
                blob = (circle_polygon(0.0, 0.0, r, 10) * [1.0, rng.uniform(0.5, 1.0)]) @ rotation(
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
        zone = opening_zone(o, DOOR_CLEARANCE + 0.2)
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
        m_ = raster.mask(gap.corners)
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
                ray = raster.mask(rect_polygon(mid[0], mid[1], length, 0.1, ang))
                if ray is not None:
                    sub = state[ray[0], ray[1]]
                    sub[ray[2] & (sub == UNKNOWN)] = FREE
    return state, traits


def _large_parts(raster: PlanRaster, blocked: np.ndarray) -> int:
    """The number of parts of the robot's space of at least RAGGED_MIN_PART m^2."""
    from scipy import ndimage

    labels, _ = ndimage.label(raster.robot_space(blocked))
    sizes = np.bincount(labels.ravel())[1:] * PLAN_RESOLUTION**2
    return int((sizes >= RAGGED_MIN_PART).sum())
