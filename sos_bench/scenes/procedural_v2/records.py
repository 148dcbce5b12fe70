"""The v2 generator's parameters and its records: ``Solid``, ``Opening`` and the plan
``PlanV2`` (the package docstring says what each parameter governs)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..building_parts import Rect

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

FREE, OCCUPIED, UNKNOWN = 0, 1, -1  # the cells of a SLAM plan's state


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
    """A v2 building in its plan frame; ``turn`` (rad about z, ``to_world``) places it in the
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
