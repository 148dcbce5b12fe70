"""The plan of a v2 building: its family drawn first from the seed (``procedural_v2_family``
reads it alone), then the family's draft, its furniture or its SLAM map, and its turn."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ..building_parts import mm
from .drafts import apartment_draft, hall_draft, office_draft
from .furnishing import add_chamfers, furnish
from .geometry import as_tuple
from .raster import PlanRaster, keep_out
from .records import (
    FAMILIES,
    FAMILY_WEIGHTS,
    HALL_WALL_HEIGHT,
    SLAM_BASE_WEIGHTS,
    SLAM_BASES,
    TRAITS,
    TURN_PROBABILITY,
    WALL_HEIGHT,
    PlanV2,
    Solid,
)
from .slam import slam_state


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
    draft = {"apartment": apartment_draft, "office": office_draft, "hall": hall_draft}[base](pick)
    height = mm(pick.uniform(*HALL_WALL_HEIGHT)) if base == "hall" else WALL_HEIGHT
    turn_rng = np.random.default_rng(turn_ss)
    turn = (
        float(turn_rng.uniform(0.0, math.pi / 2)) if turn_rng.random() < TURN_PROBABILITY else 0.0
    )

    solids: list[Solid] = []
    state = None
    if family == "slam":
        state, slam_traits = slam_state(np.random.default_rng(map_ss), draft)
        state.flags.writeable = False  # the plan is cached and shared
        traits = set(draft.traits) | slam_traits
    else:
        raster = PlanRaster(0.0, 0.0, *draft.size)
        for wall in draft.walls:
            raster.fill_rect(wall)
        for o in draft.openings:
            keep_out(raster, o)
        rng = np.random.default_rng(furniture_ss)
        add_chamfers(rng, draft, raster, height)
        furnish(rng, draft, raster, solids, height)
        solids = (
            [Solid("wall", as_tuple(w.corners), 0.0, height) for w in draft.walls]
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
