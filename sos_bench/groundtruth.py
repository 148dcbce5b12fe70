"""Ground truth of an episode (paper Sec. III-B, Alg. 1 and Sec. IV-A).

For a start S (world xy) and a target T (world xyz):
- the candidate set G (visibility.candidate_set) and the shortest inspection path from S to G
  (geodesics.shortest_path_to_set): its polyline, length l and goal G_opt;
- the shortest navigation path from S to T, or to the navigable cell centre nearest T when T's
  own cell is not navigable;
- the navigation path's length until the first point from which T is observable with some yaw
  (the rule of candidate_set, evaluated at points every NAVIGATION_SAMPLE_STEP along the path).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from .geodesics import PathResult, shortest_path, shortest_path_to_set
from .grid import Grid
from .raycast import RayCaster
from .spec import DEFAULT_SPEC, Spec
from .visibility import VisibilityRule, candidate_set, visibility_rule

NAVIGATION_SAMPLE_STEP = 0.01
"""m: spacing of the points tested for visibility along the navigation path."""


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """goal_set: bool [H, W] (G). inspection: the shortest path S -> G (None when G is empty or
    unreachable). navigation: the shortest path S -> T (None when unreachable).
    navigation_visible_length: metres along ``navigation`` until T is first observable
    (inf when it never is)."""

    goal_set: np.ndarray
    inspection: PathResult | None
    navigation: PathResult | None
    navigation_visible_length: float


def navigation_goal(grid: Grid, target_xy: npt.ArrayLike) -> np.ndarray:
    """T's own position when its cell is navigable, else the nearest navigable cell centre."""
    target_xy = np.asarray(target_xy, dtype=np.float64).reshape(2)
    if grid.is_free(target_xy[None])[0]:
        return target_xy
    rows, cols = np.nonzero(grid.free)
    if len(rows) == 0:
        raise ValueError("the grid has no navigable cell")
    centres = grid.cell_centers(rows, cols)
    k = int(np.argmin(np.hypot(*(centres - target_xy).T)))
    return centres[k]


def resample_polyline(points: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """(points [M, 2], arc length [M]) every `step` metres along the polyline, ends included."""
    points = np.asarray(points, dtype=np.float64)
    seg = np.diff(points, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    total = cum[-1]
    s = np.append(np.arange(0.0, total, step), total)
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    frac = np.where(seg_len[k] > 0, (s - cum[k]) / np.where(seg_len[k] > 0, seg_len[k], 1.0), 0.0)
    return points[k] + seg[k] * frac[:, None], s


def visible_length_along(
    caster: RayCaster,
    path: PathResult,
    target: npt.ArrayLike,
    floor_height: float,
    spec: Spec = DEFAULT_SPEC,
    rule: VisibilityRule | str | None = None,
    normal: npt.ArrayLike | None = None,
) -> float:
    """Arc length along ``path`` of the first sample point from which T is observable facing it
    by ``rule`` (default geometric; inf if none); normal: n_T of a surface target."""
    pts, s = resample_polyline(path.points, NAVIGATION_SAMPLE_STEP)
    seen = visibility_rule(rule).observable_facing(caster, pts, target, floor_height, spec, normal)
    hits = np.flatnonzero(seen)
    return float(s[hits[0]]) if len(hits) else float("inf")


def ground_truth(
    grid: Grid,
    caster: RayCaster,
    start_xy: npt.ArrayLike,
    target: npt.ArrayLike,
    spec: Spec = DEFAULT_SPEC,
    *,
    goal_set: np.ndarray | None = None,
    rule: VisibilityRule | str | None = None,
    normal: npt.ArrayLike | None = None,
    navigation_goal_xy: npt.ArrayLike | None = None,
    reach: float | None = None,
) -> GroundTruth:
    """The inspection and navigation ground truth of one start/target pair, by the visibility
    ``rule`` (default geometric, the rule of episode files). A surface target gives its
    ``normal`` n_T and its approach point as ``navigation_goal_xy`` (surface.approach_point:
    the navigation path's end instead of T's floor position; docs/spec.md section 16).
    reach (m): a guess of the geodesic distance from S to the navigation goal (episode
    sampling's pre-check gives one): speed only, the same paths (geodesics.shortest_path)."""
    target = np.asarray(target, dtype=np.float64).reshape(3)
    start_xy = np.asarray(start_xy, dtype=np.float64).reshape(2)
    G = candidate_set(grid, caster, target, spec, rule, normal) if goal_set is None else goal_set
    inspection = shortest_path_to_set(grid, start_xy, G, reach=reach) if G.any() else None
    goal = (
        navigation_goal(grid, target[:2])
        if navigation_goal_xy is None
        else np.asarray(navigation_goal_xy, dtype=np.float64).reshape(2)
    )
    navigation = shortest_path(grid, start_xy, goal, reach=reach)
    visible = (
        visible_length_along(caster, navigation, target, grid.floor_height, spec, rule, normal)
        if navigation is not None
        else float("inf")
    )
    return GroundTruth(
        goal_set=G, inspection=inspection, navigation=navigation, navigation_visible_length=visible
    )


def episode_ground_truth(
    grid: Grid,
    caster: RayCaster,
    episode: Any,
    spec: Spec = DEFAULT_SPEC,
    *,
    rule: VisibilityRule | str | None = None,
) -> GroundTruth:
    """``ground_truth`` of a stored episode (an ``episodes.Episode``) from its start and target:
    a surface target's normal and approach point (the end of its navigation path, chosen when
    it was sampled; docs/spec.md section 16) are the episode's own."""
    normal = episode.surface_normal
    return ground_truth(
        grid,
        caster,
        episode.start_position[:2],
        episode.target_position,
        spec,
        rule=rule,
        normal=normal,
        navigation_goal_xy=None if normal is None else episode.navigation_path[-1],
    )
