"""The paths stored in the committed test splits are shortest paths, checked against an exact
solver (extremitypathfinder: Euclidean shortest paths in the polygon of free cells), on a seeded
sample of each split's episodes (docs/spec.md section 7; the standard of tests/test_geodesics.py:
within 1 % of the exact length, never shorter than it beyond 1e-4 m).

For each sampled episode:
- the inspection path is inside the polygon of free cells and as long as stored; its length is
  within 1 % of the exact shortest distance from S to the nearest cell centre of G, never
  shorter; its end G_opt is a cell of G, and G has ``visible_cell_count`` cells;
- the navigation path likewise against the exact distance from S to its end, which is T's floor
  position or the nearest navigable cell centre (section 7), or for a surface target its
  approach point A (section 16: the navigable cell centre of S's island nearest the seek point,
  at most approach_tolerance from it; found here by brute force);
- ``navigation_visible_length`` is the arc length of the first point of the stored navigation
  path, sampled every 0.01 m, from which T is observable facing it.

Only the part of S's island that the paths can use is handed to the solver: the exact path
from S to P is no longer than the stored one (length L), so it stays in the ellipse
|x - S| + |x - P| <= L, and the paths shorter than L from S to any cell of a set stay in the
union of such ellipses; the exact distance in such a crop is the one in the whole island
(tests/test_geodesics.py keeps the solver to a few hundred corners, as here: it is pure Python
without numba).

G_opt is the nearest cell of G, not only a cell of it: with d(v) the exact distance from S to
each vertex v of the solver's visibility graph (Dijkstra; d(S) = 0), the distance to a cell
centre g is the least d(v) + |v - g| over the v that see g (the exact path reaches g from the
last corner it turns at, or straight from S); no cell of G may be nearer than the stored length
allows (1 %). G itself comes from the project's visibility rule (``candidate_set``, checked by
tests/test_visibility.py); this file checks the paths.

The sample (8 episodes, 4 scenes) takes about 15 s of CPU, half of it in the solver.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
import shapely
from extremitypathfinder import PolygonEnvironment
from extremitypathfinder import utils as epf_utils
from scipy import ndimage
from shapely.geometry import LineString, box
from shapely.geometry.polygon import orient

from sos_bench.cache import CacheSettings
from sos_bench.context import SceneContext
from sos_bench.episodes.io import read_episodes
from sos_bench.episodes.resolve import load_episode_scene
from sos_bench.surface import DEFAULT_SURFACE
from sos_bench.visibility import GEOMETRIC, candidate_set

ROOT = Path(__file__).resolve().parents[1]
SPLITS = ("sos-procedural-v1", "sos-procedural-v2", "sos-real-v1", "sos-surface-v1")
SEED = 27
"""The sample: per split, one scene drawn with numpy's default_rng(SEED), then
EPISODES_PER_SPLIT of its episodes (one scene each keeps the scene loading, most of the time,
to a few seconds)."""
EPISODES_PER_SPLIT = 2
REL_TOL = 0.01
"""docs/spec.md section 7 and tests/test_geodesics.py: within 1 % of the exact length."""
ABS_TOL = 1e-4
"""m: never shorter than exact beyond this (the exact polygon is shrunk by 1e-4 cell)."""
SHRINK = 1e-4
"""cells: the polygon of free cells is shrunk by this, so that cells touching only at a corner
are not connected (the grid's rule, docs/spec.md section 7)."""
# the approach point's constants (docs/spec.md section 16), written out: the test re-derives A
APPROACH_DISTANCE, APPROACH_TOLERANCE, TOP_MAX_TILT_DEG = 1.0, 0.75, 20.0
SLACK = 1e-3
"""m: the crops reach this beyond the stored length, which the exact length cannot exceed."""
SAMPLE_STEP = 0.01  # m: the navigation path's sample points for the first view (section 7)


def test_the_approach_constants_are_the_specs():
    assert (DEFAULT_SURFACE.approach_distance, DEFAULT_SURFACE.approach_tolerance) == (
        APPROACH_DISTANCE,
        APPROACH_TOLERANCE,
    )
    assert DEFAULT_SURFACE.top_max_tilt_deg == TOP_MAX_TILT_DEG


def _sample(split: str) -> list[str]:
    episodes, _ = _split(split)
    rng = np.random.default_rng([SEED, SPLITS.index(split)])
    scene = rng.choice(sorted({e.scene_id for e in episodes}))
    ids = sorted(e.episode_id for e in episodes if e.scene_id == scene)
    return sorted(rng.choice(ids, size=EPISODES_PER_SPLIT, replace=False).tolist())


@functools.cache
def _split(split: str):
    episodes, meta = read_episodes(ROOT / "datasets" / split / "test.parquet")
    return episodes, meta


@functools.cache
def _context(split: str, scene_id: str) -> SceneContext:
    _, meta = _split(split)
    scene = load_episode_scene(meta, scene_id)
    return SceneContext.from_scene(scene, meta.spec, cache=CacheSettings.from_env())


def _cases():
    return [(split, eid) for split in SPLITS for eid in _sample(split)]


class Exact:
    """extremitypathfinder on the polygon (cell units, of the grid's lattice) of the free cells
    of ``mask`` that are 4-connected to the start's cell; lengths in metres."""

    def __init__(self, grid, mask: np.ndarray, start_xy: np.ndarray):
        self.grid = grid
        rows, cols = np.nonzero(mask)
        self.r0, self.c0 = rows.min(), cols.min()
        sub = mask[self.r0 : rows.max() + 1, self.c0 : cols.max() + 1]
        boxes = []
        for i in range(sub.shape[0]):
            edges = np.diff(np.concatenate([[0], sub[i].astype(np.int8), [0]]))
            starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
            boxes += [box(a, i, b, i + 1) for a, b in zip(starts, ends, strict=True)]
        poly = shapely.unary_union(boxes).buffer(-SHRINK, join_style="mitre")
        s = shapely.Point(self.cells(start_xy))
        if poly.geom_type != "Polygon":
            (poly,) = [p for p in poly.geoms if p.covers(s)]
        assert poly.covers(s)
        self.polygon = orient(poly, 1.0)  # boundary counter-clockwise, holes clockwise
        # jittered by up to 2e-5 cell, as in tests/test_geodesics.py: on the exact lattice a
        # segment along edges through two obstacles' touching corners is taken for visible
        rng = np.random.default_rng(0)

        def jitter(ring):
            pts = np.asarray(ring.coords[:-1])
            return pts + rng.uniform(-2e-5, 2e-5, pts.shape)

        outer, holes = jitter(self.polygon.exterior), [jitter(h) for h in self.polygon.interiors]
        self.solver_polygon = shapely.Polygon(outer, holes)  # the polygon the solver sees
        shapely.prepare(self.solver_polygon)
        self.env = PolygonEnvironment()
        self.env.store(outer, holes)  # and prepares the visibility graph
        self.start = self.cells(start_xy)

    def cells(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64)
        return (xy - self.grid.origin) / self.grid.resolution - [self.c0, self.r0]

    def distance(self, goal_xy) -> float:
        _, length = self.env.find_shortest_path(tuple(self.start), tuple(self.cells(goal_xy)))
        assert length is not None, "the exact solver finds no path"
        return length * self.grid.resolution

    def covers(self, polyline) -> bool:
        return bool(self.polygon.covers(LineString(self.cells(polyline))))

    def nearer_than(self, xy: np.ndarray, limit: float) -> np.ndarray:
        """bool [N]: the exact distance from S to each point [N, 2] is below ``limit`` (m).

        With d(v) the exact distance from S to each vertex v of the solver's visibility graph
        (Dijkstra; d(S) = 0), the distance to a point p is the least d(v) + |v - p| over the v
        that see p (the exact path reaches p from the last vertex it turns at, or from S); so p is
        nearer than ``limit`` iff some v with d(v) + |v - p| < limit sees p (the segment v-p is
        in the closed polygon)."""
        env = self.env
        coords = np.append(env.coords, [self.start, self.start], axis=0)
        start = env.idx_start
        reprs, dists = epf_utils.cmp_reps_n_distances(start, coords)
        env.reprs_n_distances[start] = (reprs, dists)
        graph = env.graph.copy()
        for i in env.get_visible_idxs(start, set(env.graph.nodes), coords, reprs, dists):
            graph.add_edge(start, i, weight=dists[i])
        d = nx.single_source_dijkstra_path_length(graph, start, weight="weight")
        nodes = np.array(list(d), dtype=np.int64)
        via, dv = coords[nodes], np.array([d[n] for n in nodes]) * self.grid.resolution
        p = self.cells(xy)
        bound = dv[None, :] + np.linalg.norm(p[:, None, :] - via[None, :, :], axis=2) * (
            self.grid.resolution
        )
        pi, vi = np.nonzero(bound < limit)
        nearer = np.zeros(len(p), dtype=bool)
        if len(pi):
            lines = shapely.linestrings(np.stack([p[pi], via[vi]], axis=1))
            seen = shapely.covers(self.solver_polygon, lines) | np.all(p[pi] == via[vi], axis=1)
            nearer[pi[seen]] = True
        return nearer


def island_of(grid, xy) -> np.ndarray:
    (r,), (c,) = grid.world_to_cell(np.asarray(xy, dtype=np.float64)[None])
    return grid.islands == grid.islands[r, c]


def crop(grid, island: np.ndarray, start, ends, length: float) -> np.ndarray:
    """The cells of ``island`` that a path from ``start`` to one of the points ``ends`` [N, 2]
    no longer than ``length`` can touch: |c - S| + min over the ends |c - P| within half a cell
    diagonal of ``length`` at the cell centre c (a union of ellipses)."""
    if len(ends) == 0:
        return np.zeros_like(island)
    rows, cols = np.nonzero(island)
    centres = grid.cell_centers(rows, cols)
    reach = np.hypot(*(centres - start).T)
    ends = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
    if len(ends) == 1:
        reach = reach + np.hypot(*(centres - ends[0]).T)
    else:  # the distance to the nearest end, from a transform over the lattice of cell centres
        marks = np.zeros(island.shape, dtype=bool)
        (er, ec) = grid.world_to_cell(ends)
        marks[er, ec] = True
        to_ends = ndimage.distance_transform_edt(~marks) * grid.resolution
        reach = reach + to_ends[rows, cols]
    keep = reach <= length + grid.resolution * math.sqrt(2)
    mask = np.zeros_like(island)
    mask[rows[keep], cols[keep]] = True
    return mask


def polyline_length(points) -> float:
    return float(np.hypot(*np.diff(np.asarray(points), axis=0).T).sum())


def check_shortest(exact: Exact, path, stored_length: float, reference: float, what: str):
    assert polyline_length(path) == pytest.approx(stored_length, rel=1e-9, abs=1e-9), what
    assert exact.covers(path), f"{what} leaves the free cells"
    assert stored_length >= reference - ABS_TOL, f"{what}: {stored_length} < exact {reference}"
    assert stored_length <= reference * (1 + REL_TOL) + ABS_TOL, (
        f"{what}: {stored_length} is more than 1 % above exact {reference}"
    )


def expected_navigation_goal(grid, episode, island) -> np.ndarray:
    """T's floor position or the nearest navigable cell centre (point target); the approach point
    A (surface target), both by brute force over the cells."""
    t, n = episode.target_position, episode.target_normal
    if episode.target_kind != "surface":
        if grid.free[tuple(int(v[0]) for v in grid.world_to_cell(t[None, :2]))]:
            return t[:2]
        rows, cols = np.nonzero(grid.free)
    else:
        rows, cols = np.nonzero(island)
    centres = grid.cell_centers(rows, cols)
    if episode.target_kind != "surface":
        return centres[np.argmin(np.hypot(*(centres - t[:2]).T))]
    if n[2] >= math.cos(math.radians(TOP_MAX_TILT_DEG)):
        seek = t[:2]
    else:
        seek = t[:2] + APPROACH_DISTANCE * n[:2] / np.hypot(n[0], n[1])
    dist = np.hypot(*(centres - seek).T)
    k = np.flatnonzero(dist == dist.min())[0]  # ties: the first cell in row-major order
    assert dist[k] <= APPROACH_TOLERANCE
    return centres[k]


def first_view_length(context, episode) -> float:
    path = np.asarray(episode.navigation_path)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
    s = np.append(np.arange(0.0, cum[-1], SAMPLE_STEP), cum[-1])
    points = np.column_stack([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])])
    normal = episode.target_normal if episode.target_kind == "surface" else None
    seen = GEOMETRIC.observable_facing(
        context.caster,
        points,
        episode.target_position,
        context.grid.floor_height,
        context.spec,
        normal,
    )
    assert seen.any()
    return float(s[np.argmax(seen)])


def test_the_sample_covers_every_committed_split():
    cases = _cases()
    assert {split for split, _ in cases} == set(SPLITS)
    assert len(cases) == len(SPLITS) * EPISODES_PER_SPLIT
    assert _cases() == cases  # seeded: the same sample every run


@pytest.mark.parametrize(("split", "episode_id"), _cases())
def test_stored_paths_are_shortest(split, episode_id):
    episodes, _ = _split(split)
    (e,) = [e for e in episodes if e.episode_id == episode_id]
    context = _context(split, e.scene_id)
    grid = context.grid
    start = e.start_position[:2]
    island = island_of(grid, start)
    surface = e.target_kind == "surface"

    # inspection: G, G_opt in it, the path against the exact distance to the nearest cell of G
    goal_set = candidate_set(
        grid, context.caster, e.target_position, context.spec, None,
        e.target_normal if surface else None,
    )  # fmt: skip
    assert int(goal_set.sum()) == e.visible_cell_count
    goal = e.inspection_goal[:2]
    np.testing.assert_array_equal(e.inspection_path[0], start)
    np.testing.assert_array_equal(e.inspection_path[-1], goal)
    (gr,), (gc,) = grid.world_to_cell(goal[None])
    assert goal_set[gr, gc] and np.allclose(goal, grid.cell_centers(gr, gc), atol=1e-9)
    nav_goal = expected_navigation_goal(grid, e, island)
    length = e.inspection_path_length
    limit = (length - ABS_TOL) / (1 + REL_TOL)  # no cell of G may be nearer (1 %)
    rows, cols = np.nonzero(goal_set & island)
    centres = grid.cell_centers(rows, cols)
    centres = centres[np.hypot(*(centres - start).T) < limit]
    # one solver for the three checks: the island's cells within reach of each (docstring)
    reach = crop(grid, island, start, goal[None], length + SLACK)
    reach |= crop(grid, island, start, centres, limit)
    reach |= crop(grid, island, start, nav_goal[None], e.navigation_path_length + SLACK)
    exact = Exact(grid, reach, start)
    check_shortest(exact, e.inspection_path, length, exact.distance(goal), f"{episode_id} G_opt")
    nearer = exact.nearer_than(centres, limit)
    assert not nearer.any(), f"{episode_id}: cells of G nearer than G_opt: {centres[nearer][:3]}"

    # navigation: to T's floor position (nearest navigable centre) or the approach point
    np.testing.assert_array_equal(e.navigation_path[0], start)
    np.testing.assert_allclose(e.navigation_path[-1], nav_goal, rtol=0, atol=1e-12)
    length = e.navigation_path_length
    assert e.geodesic_distance == length
    assert e.euclidean_distance == pytest.approx(np.hypot(*(nav_goal - start)), rel=1e-12)
    check_shortest(
        exact, e.navigation_path, length, exact.distance(nav_goal), f"{episode_id} navigation"
    )
    assert e.navigation_visible_length == pytest.approx(first_view_length(context, e), abs=1e-9)
