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

The modules, by concept: ``records`` (parameters, ``Solid``, ``Opening``, ``PlanV2``),
``geometry`` (plan polygons), ``furniture`` (the catalogue and the spaces' menus), ``raster``
(the placement raster and its check), ``drafts`` (the families' walls, openings and spaces),
``furnishing`` (furniture, pillars, cubicles and slanted walls placed on a draft), ``slam`` (a
draft drawn as a SLAM map), ``plan`` (``procedural_v2_family``, ``procedural_v2_plan``) and
``mesh`` (``plan_mesh``, ``procedural_v2_scene``). What they share with v1 is in
``sos_bench.scenes.building_parts``.
"""

from __future__ import annotations

from ..building_parts import Rect
from .furniture import AGAINST_WALL, AREA_PER_PIECE, DEFAULT_AREA_PER_PIECE, FREE_STANDING, MENUS
from .mesh import plan_mesh, prism_mesh, procedural_v2_scene
from .plan import build_procedural_v2_plan, procedural_v2_family, procedural_v2_plan
from .records import (
    CEILING_GAP,
    CHECK_RADIUS,
    CIRCLE_SIDES,
    DOOR_CLEARANCE,
    DOOR_MARGIN,
    DOOR_WIDTH,
    FAMILIES,
    FAMILY_WEIGHTS,
    FREE,
    GENERATOR_VERSION,
    HALL_WALL_HEIGHT,
    OCCUPIED,
    PIECE_GAP,
    PLACEMENT_ATTEMPTS,
    PLAN_RESOLUTION,
    RAGGED_MIN_PART,
    SLAM_AREA_PER_TRACE,
    SLAM_BASE_WEIGHTS,
    SLAM_BASES,
    SLAM_GAP_PROBABILITY,
    SLAM_MARGIN,
    SLAM_SPECKS,
    SPLIT_WINDOW,
    TRAITS,
    TURN_PROBABILITY,
    UNKNOWN,
    WALL_HEIGHT,
    WALL_THICKNESS,
    Opening,
    PlanV2,
    Solid,
)

__all__ = [
    "AGAINST_WALL",
    "AREA_PER_PIECE",
    "CEILING_GAP",
    "CHECK_RADIUS",
    "CIRCLE_SIDES",
    "DEFAULT_AREA_PER_PIECE",
    "DOOR_CLEARANCE",
    "DOOR_MARGIN",
    "DOOR_WIDTH",
    "FAMILIES",
    "FAMILY_WEIGHTS",
    "FREE",
    "FREE_STANDING",
    "GENERATOR_VERSION",
    "HALL_WALL_HEIGHT",
    "MENUS",
    "OCCUPIED",
    "PIECE_GAP",
    "PLACEMENT_ATTEMPTS",
    "PLAN_RESOLUTION",
    "RAGGED_MIN_PART",
    "SLAM_AREA_PER_TRACE",
    "SLAM_BASES",
    "SLAM_BASE_WEIGHTS",
    "SLAM_GAP_PROBABILITY",
    "SLAM_MARGIN",
    "SLAM_SPECKS",
    "SPLIT_WINDOW",
    "TRAITS",
    "TURN_PROBABILITY",
    "UNKNOWN",
    "WALL_HEIGHT",
    "WALL_THICKNESS",
    "Opening",
    "PlanV2",
    "Rect",
    "Solid",
    "build_procedural_v2_plan",
    "plan_mesh",
    "prism_mesh",
    "procedural_v2_family",
    "procedural_v2_plan",
    "procedural_v2_scene",
]
