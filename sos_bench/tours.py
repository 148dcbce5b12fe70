"""The shortest tour: the ground truth of an inspection round (docs/spec.md section 17).

For a start S and candidate sets G_1..G_K (bool [H, W] masks, one per target, from
``visibility.candidate_set``), a **tour** is a path from S through a goal point of every G_k,
where goal points are cell centres as in Alg. 1 (``geodesics.shortest_path_to_set``): the
polyline S -> g_1 -> ... -> g_L, each leg a shortest path, every g_l the centre of a cell of some
G_k and every G_k holding at least one g_l. One goal serves every target whose G_k holds it (a
cell that sees two targets serves both); turning in place is free, so a goal is only a point.

- ``shortest_tour``: the shortest tour, the targets in any order;
- ``ordered_tour``: the shortest tour serving the targets in a given order (goal l serves the
  next targets of the order whose sets hold it, at least one);
- ``nearest_first_tour``: ``ordered_tour`` in the order of increasing straight-line (floor
  plane) distance from S to the targets, ties by index: what a naive robot does;
- ``greedy_tour``: from S repeatedly the shortest path to the nearest G_k not yet served (one
  distance field per leg): what ``oracle-greedy`` follows;
- ``shortest_tour_with_subsets``: ``shortest_tour`` and the length of the shortest tour serving
  each non-empty subset of the targets (the reference of the progress-weighted PPL), traced from
  the programme's fields R_M, which it computes for every M anyway.

Algorithm (a subset dynamic programme over distance fields, Held-Karp with fields for cities).
For a set M of targets still to serve let R_M(x) be the length of the shortest path from x that
serves M, and next(M) the targets that may come first (all of M; in an ordered tour the first of
M in the order). Then R_{} = 0 and

    R_M(x) = min over k in next(M), c in G_k of  d(x, c) + R_{M - k}(c),

a distance field from the cells of the G_k, k in next(M), seeded with the values v_M(c) = min
over those k of R_{M - k}(c): ``seeded_fields.seeded_distance_field``, computed for M in order of
size (2^K - 1 fields for ``shortest_tour``; K for ``ordered_tour``). The tour is then traced
forward: from p = S and M = all targets, the leg is ``shortest_path_to_set(grid, p, cells of the
G_k for k in next(M), goal_values=v_M, field=R_M)``, the any-angle path to the goal c of least
|path| + v_M(c), with the descent, exact visibility-graph refinement and string pulling of a
single-target path; c serves every target of next(M) whose set holds it (repeatedly, in an ordered
tour), M loses them and p becomes c. The legs' lengths are polyline lengths, so a tour is never
shorter than the exact one; the fields (shortest polylines through cell centres) only choose the
order and the goals. With K = 1 the tour is ``shortest_path_to_set(grid, S, G_1)`` itself, today's
inspection ground truth, bit for bit. ``tests/test_tours.py`` checks every tour against the
exact optimum over all K! orders on an exact polygon solver.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .freespace import segments_are_free
from .geodesics import (
    GeodesicError,
    PathResult,
    PointNotFreeError,
    polyline_length,
    shortest_path_to_set,
)
from .grid import Grid
from .seeded_fields import CentreGraph, centre_graph, seeded_distance_field

__all__ = [
    "MAX_TARGETS",
    "Tour",
    "TourError",
    "greedy_tour",
    "nearest_first_order",
    "nearest_first_tour",
    "ordered_tour",
    "shortest_tour",
    "shortest_tour_parts",
    "shortest_tour_with_subsets",
]

MAX_TARGETS = 8
"""Targets per tour at most (2^K - 1 fields: 255 at K = 8)."""


class TourError(GeodesicError):
    """A tour query cannot be answered as asked (bad sets, order or targets)."""


@dataclass(frozen=True, eq=False)
class Tour:
    """A tour. legs: one shortest path per goal, the first from the start, each next from the
    previous goal (``PathResult``: points, length, goal_xy, goal_cell). served: per leg, the
    targets (indices into the input sets) its goal serves first, ascending. order: the targets in
    the order served (``served`` flattened). points: float64 [M, 2], the legs joined (the start
    first, each goal once). length: polyline length of ``points`` (m). first_seen: per target
    (input order), the arc length (m) along the tour of the goal that serves it (the sum of the
    lengths of the legs up to it)."""

    legs: tuple[PathResult, ...]
    served: tuple[tuple[int, ...], ...]
    order: tuple[int, ...]
    points: np.ndarray
    length: float
    first_seen: tuple[float, ...]

    @property
    def goal_cells(self) -> tuple[tuple[int, int], ...]:
        """(row, col) of each leg's goal."""
        return tuple(leg.goal_cell for leg in self.legs)

    @property
    def goal_points(self) -> np.ndarray:
        """float64 [L, 2]: each leg's goal (a cell centre)."""
        return np.array([leg.goal_xy for leg in self.legs], dtype=np.float64).reshape(-1, 2)


def nearest_first_order(start_xy: npt.ArrayLike, targets_xy: npt.ArrayLike) -> tuple[int, ...]:
    """Target indices by increasing floor-plane distance from the start (targets [K, 2] or
    [K, 3] world coordinates; ties: the smaller index first)."""
    s = np.asarray(start_xy, dtype=np.float64).reshape(-1)[:2]
    t = np.asarray(targets_xy, dtype=np.float64)
    if t.ndim != 2 or t.shape[1] not in (2, 3) or len(t) == 0:
        raise TourError(f"targets must be a [K, 2] or [K, 3] array of points, got shape {t.shape}")
    d = np.hypot(t[:, 0] - s[0], t[:, 1] - s[1])
    return tuple(int(k) for k in np.lexsort((np.arange(len(t)), d)))


def shortest_tour(
    grid: Grid,
    start_xy: npt.ArrayLike,
    goal_sets: Sequence[npt.ArrayLike],
    *,
    graph: CentreGraph | None = None,
) -> Tour | None:
    """The shortest tour from start_xy through every goal set, in any order (module docstring).
    None when a set has no free cell in the start's connected region. graph: optionally
    ``seeded_fields.centre_graph(grid, island)`` of the start's island, built once for several
    episodes (by default built here; unused when K = 1)."""
    sets = _check_sets(grid, goal_sets)
    return _tour(grid, start_xy, sets, None, graph)


def shortest_tour_with_subsets(
    grid: Grid,
    start_xy: npt.ArrayLike,
    goal_sets: Sequence[npt.ArrayLike],
    *,
    graph: CentreGraph | None = None,
) -> tuple[Tour, tuple[float, ...]] | None:
    """``shortest_tour`` and the subset lengths: for every non-empty set M of the targets (entry
    M - 1, bit k for target k) the length (m) of the shortest tour from start_xy serving exactly
    the targets of M, traced like the tour from the same fields R_M (2^K - 1 fields in all, as
    ``shortest_tour``; each subset costs its legs' path extraction only). The last entry is the
    tour's length. None when a set has no free cell in the start's connected region."""
    found = shortest_tour_parts(grid, start_xy, goal_sets, graph=graph)
    return None if found is None else found[:2]


def shortest_tour_parts(
    grid: Grid,
    start_xy: npt.ArrayLike,
    goal_sets: Sequence[npt.ArrayLike],
    *,
    graph: CentreGraph | None = None,
) -> tuple[Tour, tuple[float, ...], dict[int, np.ndarray]] | None:
    """``shortest_tour_with_subsets`` and the fields it computed (m, by state M: R_M of the
    module docstring; none when K = 1), for the other tours of the same start and sets
    (``ordered_tour``'s ``fields``, ``greedy_tour``'s ``reach_fields``: the same tours, sooner)."""
    sets = _check_sets(grid, goal_sets)
    start, region, goals = _start_and_goals(grid, start_xy, sets)
    if not all(g.any() for g in goals):
        return None
    if len(goals) == 1:
        tour = _tour(grid, start, sets, None, graph)
        return None if tour is None else (tour, (tour.length,), {})
    programme = _Programme(grid, start, region, goals, None, graph)
    full = (1 << len(goals)) - 1
    lengths = [programme.trace(m).length for m in range(1, full)]
    tour = programme.trace(full)
    return tour, (*lengths, tour.length), programme.fields


def greedy_tour(
    grid: Grid,
    start_xy: npt.ArrayLike,
    goal_sets: Sequence[npt.ArrayLike],
    *,
    reach_fields: dict[int, np.ndarray] | None = None,
) -> Tour | None:
    """The greedy tour (what ``oracle-greedy`` follows): from the start, repeatedly the
    shortest path (``geodesics.shortest_path_to_set``, one distance field per leg) to the
    nearest goal centre of the union of the sets not yet served; the goal serves every unserved
    target whose set holds it. None when a set has no free cell in the start's connected
    region. With K = 1 it is ``shortest_tour``. reach_fields: optionally fields (m) holding,
    at state 1 << k, a distance from every cell to set k (``shortest_tour_parts``' R_M): each
    leg's guess of its length (``shortest_path_to_set``'s ``reach``: speed only, the same
    tour)."""
    sets = _check_sets(grid, goal_sets)
    start, _, goals = _start_and_goals(grid, start_xy, sets)
    if not all(g.any() for g in goals):
        return None
    legs: list[PathResult] = []
    served: list[tuple[int, ...]] = []
    p, m = start, (1 << len(goals)) - 1
    while m:
        left = _next_targets(m, None)
        leg = shortest_path_to_set(
            grid,
            p,
            np.logical_or.reduce([goals[k] for k in left]),
            reach=_leg_guess(grid, p, left, reach_fields),
        )
        if leg is None:  # every set is in the region: unreachable only by an internal error
            raise GeodesicError("internal error: a greedy leg found no goal")
        i, j = leg.goal_cell
        now = tuple(k for k in left if goals[k][i, j])
        legs.append(leg)
        served.append(now)
        m &= ~sum(1 << k for k in now)
        p = leg.goal_xy
    return _join(legs, served, len(goals))


def ordered_tour(
    grid: Grid,
    start_xy: npt.ArrayLike,
    goal_sets: Sequence[npt.ArrayLike],
    order: Sequence[int],
    *,
    graph: CentreGraph | None = None,
    fields: dict[int, np.ndarray] | None = None,
) -> Tour | None:
    """The shortest tour serving the sets in ``order`` (a permutation of 0..K-1). None when a
    set has no free cell in the start's connected region. graph: as in ``shortest_tour``.
    fields: optionally ``shortest_tour_parts``' fields for the same start, sets and graph: the
    field of each one-target state is taken from them (the same field: speed only)."""
    sets = _check_sets(grid, goal_sets)
    perm = tuple(int(k) for k in order)
    if sorted(perm) != list(range(len(sets))):
        raise TourError(f"order must be a permutation of 0..{len(sets) - 1}, got {perm}")
    return _tour(grid, start_xy, sets, perm, graph, fields)


def nearest_first_tour(
    grid: Grid,
    start_xy: npt.ArrayLike,
    goal_sets: Sequence[npt.ArrayLike],
    targets_xy: npt.ArrayLike,
    *,
    graph: CentreGraph | None = None,
    fields: dict[int, np.ndarray] | None = None,
) -> Tour | None:
    """``ordered_tour`` in ``nearest_first_order(start_xy, targets_xy)``."""
    order = nearest_first_order(start_xy, targets_xy)
    if len(order) != len(goal_sets):
        raise TourError(f"{len(order)} targets for {len(goal_sets)} goal sets")
    return ordered_tour(grid, start_xy, goal_sets, order, graph=graph, fields=fields)


# --------------------------------------------------------------------------------------------


def _leg_guess(
    grid: Grid, p: np.ndarray, left: list[int], fields: dict[int, np.ndarray] | None
) -> float | None:
    """The least of the fields of states 1 << k, k in ``left``, at p's cell (None without
    fields or where none is finite)."""
    if fields is None or any(1 << k not in fields for k in left):
        return None
    (r,), (c,) = grid.world_to_cell(np.asarray(p, dtype=np.float64).reshape(1, 2))
    guess = min(float(fields[1 << k][r, c]) for k in left)
    return guess if np.isfinite(guess) else None


def _check_sets(grid: Grid, goal_sets: Sequence[npt.ArrayLike]) -> list[np.ndarray]:
    sets = [np.asarray(g) for g in goal_sets]
    if not 1 <= len(sets) <= MAX_TARGETS:
        raise TourError(f"a tour takes 1 to {MAX_TARGETS} goal sets, got {len(sets)}")
    for k, g in enumerate(sets):
        if g.shape != grid.shape or g.dtype != bool:
            raise TourError(
                f"goal set {k} must be a bool mask of the grid's shape {grid.shape}, "
                f"got {g.dtype} {g.shape}"
            )
    return sets


def _next_targets(remaining: int, order: tuple[int, ...] | None) -> list[int]:
    """The targets (bit indices of ``remaining``) that may be served first."""
    if order is None:
        return [k for k in range(remaining.bit_length()) if remaining >> k & 1]
    return [next(k for k in order if remaining >> k & 1)]


def _states(k: int, order: tuple[int, ...] | None) -> list[int]:
    """The sets of targets still to serve that a tour can reach, smallest first."""
    if order is None:
        return sorted(range(1, 1 << k), key=lambda m: (m.bit_count(), m))
    return [sum(1 << t for t in order[i:]) for i in range(k - 1, -1, -1)]


def _start_and_goals(
    grid: Grid, start_xy: npt.ArrayLike, sets: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """(the start, its island, the sets' free cells in that island); refuses a bad start."""
    start = np.asarray(start_xy, dtype=np.float64).reshape(-1)
    if start.shape != (2,) or not np.all(np.isfinite(start)):
        raise ValueError(f"the start point must be a finite (x, y) pair, got {start!r}")
    if not segments_are_free(grid, start, start)[0]:
        raise PointNotFreeError("start", start)
    (r,), (c,) = grid.world_to_cell(start[None])
    region = grid.islands == grid.islands[r, c]
    return start, region, [g & grid.free & region for g in sets]


class _Programme:
    """The subset programme's fields R_M for the states of ``order`` (module docstring), and
    the forward trace of the tour serving any state M from the start."""

    def __init__(
        self,
        grid: Grid,
        start: np.ndarray,
        region: np.ndarray,
        goals: list[np.ndarray],
        order: tuple[int, ...] | None,
        graph: CentreGraph | None,
        known: dict[int, np.ndarray] | None = None,
    ) -> None:
        if graph is None:
            graph = centre_graph(grid, region)
        elif not np.array_equal(graph.cells, np.flatnonzero(region & grid.free)):
            raise TourError("the graph given is not the centre graph of the start's island")
        self.grid, self.start, self.goals, self.order = grid, start, goals, order
        self.fields: dict[int, np.ndarray] = {}  # R_M in metres (kept whole: the legs' heuristic)
        for m in _states(len(goals), order):
            if known is not None and m.bit_count() == 1 and m in known:
                # v of a one-target state is 0 on its set in any programme: the same field
                self.fields[m] = known[m]
                continue
            v = self.values(m)
            self.fields[m] = seeded_distance_field(grid, np.isfinite(v), v, graph=graph)

    def values(self, m: int) -> np.ndarray:
        """v_M: on the cells of G_k, k in next(M), the least R_{M - k}; inf elsewhere."""
        goals, v = self.goals, np.full(self.grid.shape, np.inf)
        for k in _next_targets(m, self.order):
            rest = m & ~(1 << k)
            v[goals[k]] = np.minimum(v[goals[k]], self.fields[rest][goals[k]] if rest else 0.0)
        return v

    def trace(self, m: int) -> Tour:
        """The tour from the start serving the targets of state m (path extraction only)."""
        grid, goals, order = self.grid, self.goals, self.order
        legs: list[PathResult] = []
        served: list[tuple[int, ...]] = []
        p = self.start
        while m:
            v = self.values(m)
            leg = shortest_path_to_set(grid, p, np.isfinite(v), field=self.fields[m], goal_values=v)
            if leg is None:  # every set is in the region: unreachable only by an internal error
                raise GeodesicError("internal error: a tour leg found no goal")
            i, j = leg.goal_cell
            now: list[int] = []
            while m:
                hit = [k for k in _next_targets(m, order) if goals[k][i, j]]
                if not hit:
                    break
                now += hit
                m &= ~sum(1 << k for k in hit)
            if not now:
                raise GeodesicError("internal error: a tour leg ended at a goal serving no target")
            legs.append(leg)
            served.append(tuple(sorted(now)) if order is None else tuple(now))
            p = leg.goal_xy
        return _join(legs, served, len(goals))


def _tour(
    grid: Grid,
    start_xy: npt.ArrayLike,
    sets: list[np.ndarray],
    order: tuple[int, ...] | None,
    graph: CentreGraph | None,
    known: dict[int, np.ndarray] | None = None,
) -> Tour | None:
    start, region, goals = _start_and_goals(grid, start_xy, sets)
    if not all(g.any() for g in goals):
        return None
    if len(goals) == 1:  # the single-target ground truth, by the same call
        leg = shortest_path_to_set(grid, start, sets[0])
        return None if leg is None else _join([leg], [(0,)], 1)
    programme = _Programme(grid, start, region, goals, order, graph, known)
    return programme.trace((1 << len(goals)) - 1)


def _join(legs: list[PathResult], served: list[tuple[int, ...]], k: int) -> Tour:
    points = np.concatenate([legs[0].points] + [leg.points[1:] for leg in legs[1:]])
    points.setflags(write=False)
    seen = [0.0] * k
    at = 0.0
    for leg, targets in zip(legs, served, strict=True):
        at += leg.length
        for t in targets:
            seen[t] = at
    return Tour(
        legs=tuple(legs),
        served=tuple(served),
        order=tuple(t for targets in served for t in targets),
        points=points,
        length=polyline_length(points),
        first_seen=tuple(seen),
    )
