"""The shortest tour (sos_bench/tours.py, docs/spec.md section 17) against an exact reference.

The reference (test code only): for a fixed order of the targets, the exact shortest path from
S through a goal centre of each G_k in turn is a shortest path in a staged graph: its nodes are
(v, j), v a node of the visibility graph of the polygon of free cells (the polygon's extremities,
from extremitypathfinder, and the points: S and every goal centre), j the number of targets
served so far; (v, j) - (u, j) costs |v - u| where v sees u, (c, j-1) -> (c, j) costs nothing
where c is a centre of the j-th set (so one centre serves consecutive targets). Dijkstra from
(S, 0) to the centres of the last set at stage K; the optimum is the least over all K! orders.
The polygon is that of tests/test_committed_paths_optimal.py: the free cells' squares, shrunk by
1e-4 cell so that cells touching at a corner do not connect, vertices jittered by 2e-5 cell.

Standard (docs/spec.md section 7): within 1 % of the exact length, never shorter than it beyond
ABS_TOL. The sets are blobs of a few dozen cells (the reference's cost grows with the square of
the number of goal centres) on analytic scenes at the benchmark's 0.05 m grid.
"""

from __future__ import annotations

import functools
import itertools
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
import shapely
from extremitypathfinder import PolygonEnvironment
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import box
from shapely.geometry.polygon import orient

from sos_bench.freespace import polyline_is_free
from sos_bench.geodesics import PointNotFreeError, polyline_length, shortest_path_to_set
from sos_bench.grid import Grid, compute_grid
from sos_bench.scenes.analytic import room_walls, scene_from_boxes, single_wall_room
from sos_bench.seeded_fields import centre_graph, seeded_distance_field
from sos_bench.tours import (
    Tour,
    TourError,
    greedy_tour,
    nearest_first_order,
    nearest_first_tour,
    ordered_tour,
    shortest_tour,
    shortest_tour_parts,
    shortest_tour_with_subsets,
)

ROOT = Path(__file__).resolve().parents[1]
REL_TOL = 0.01
ABS_TOL = 1e-4
"""m: never shorter than exact beyond this (the exact polygon is shrunk by 1e-4 cell)."""
SHRINK = 1e-4


@functools.cache
def pillar_scene():
    """A 5 x 4 m room with three pillars and a wall stub."""
    boxes = [
        *room_walls(0, 0, 5, 4),
        ((1.4, 1.2, 0), (1.8, 1.6, 2.0)),
        ((2.8, 2.2, 0), (3.3, 2.6, 2.0)),
        ((3.6, 0.6, 0), (3.9, 1.4, 2.0)),
        ((2.0, 3.0, 0), (2.1, 4.0, 2.5)),
    ]
    return scene_from_boxes("pillars", (-0.1, -0.1), (5.1, 4.1), boxes)


@functools.cache
def pillar_grid() -> Grid:
    return compute_grid(pillar_scene())


@functools.cache
def wall_grid() -> Grid:
    return compute_grid(single_wall_room(width=6.0, depth=4.0, wall_x=3.0, wall_to=3.0))


GRIDS = {"pillars": pillar_grid, "wall": wall_grid}


def blob(grid: Grid, xy, radius: float) -> np.ndarray:
    """The free cells whose centres lie within ``radius`` (m) of xy."""
    rows, cols = np.mgrid[0 : grid.shape[0], 0 : grid.shape[1]]
    c = grid.cell_centers(rows.ravel(), cols.ravel())
    near = (np.hypot(*(c - np.asarray(xy)).T) <= radius).reshape(grid.shape)
    return near & grid.free


def centre(grid: Grid, xy) -> np.ndarray:
    """The centre of the cell holding xy (a start at a cell centre, as sampled episodes)."""
    (r,), (c,) = grid.world_to_cell(np.asarray(xy, dtype=np.float64)[None])
    return grid.cell_centers(r, c)


class ExactTours:
    """The staged exact reference of the module docstring, for one grid, start and sets."""

    def __init__(self, grid: Grid, start_xy, sets):
        self.grid = grid
        (r,), (c,) = grid.world_to_cell(np.asarray(start_xy)[None])
        island = grid.islands == grid.islands[r, c]
        boxes = []
        for i in range(island.shape[0]):
            edges = np.diff(np.concatenate([[0], island[i].astype(np.int8), [0]]))
            starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
            boxes += [box(a, i, b, i + 1) for a, b in zip(starts, ends, strict=True)]
        poly = orient(shapely.unary_union(boxes).buffer(-SHRINK, join_style="mitre"), 1.0)
        rng = np.random.default_rng(0)

        def jitter(ring):
            pts = np.asarray(ring.coords[:-1])
            return pts + rng.uniform(-2e-5, 2e-5, pts.shape)

        outer, holes = jitter(poly.exterior), [jitter(h) for h in poly.interiors]
        solver_polygon = shapely.Polygon(outer, holes)
        shapely.prepare(solver_polygon)
        env = PolygonEnvironment()
        env.store(outer, holes)
        extremities = np.array(sorted(env.graph.nodes), dtype=np.int64)
        corner = {int(v): k for k, v in enumerate(extremities)}
        to_cells = lambda xy: (np.asarray(xy) - grid.origin) / grid.resolution  # noqa: E731
        points = [to_cells(np.asarray(start_xy, dtype=np.float64))[None]]
        self.members = []
        offset = 1
        for g in sets:
            rows, cols = np.nonzero(g & island)
            points.append(to_cells(grid.cell_centers(rows, cols)))
            self.members.append(np.arange(offset, offset + len(rows)))
            offset += len(rows)
        pts = np.concatenate(points)
        nodes = np.concatenate([pts, env.coords[extremities]])
        n_pts, n = len(pts), len(pts) + len(extremities)
        rows_e, cols_e, w_e = [], [], []
        for u, v, data in env.graph.edges(data=True):
            a, b = n_pts + corner[int(u)], n_pts + corner[int(v)]
            rows_e += [a, b]
            cols_e += [b, a]
            w_e += [data["weight"], data["weight"]]
        # points to every other node: segments covered by the solver's polygon
        ii, jj = np.triu_indices(n, k=1)
        keep = ii < n_pts
        ii, jj = ii[keep], jj[keep]
        lines = shapely.linestrings(np.stack([nodes[ii], nodes[jj]], axis=1))
        seen = shapely.covers(solver_polygon, lines) | np.all(nodes[ii] == nodes[jj], axis=1)
        ii, jj = ii[seen], jj[seen]
        w = np.maximum(np.hypot(*(nodes[ii] - nodes[jj]).T), 1e-12)
        rows_e += [*ii, *jj]
        cols_e += [*jj, *ii]
        w_e += [*w, *w]
        self.n = n
        self.adj = sp.coo_matrix((w_e, (rows_e, cols_e)), shape=(n, n)).tocsr()

    def ordered(self, order) -> float:
        """Exact length (m) of the shortest tour serving the sets in ``order``."""
        k, n = len(order), self.n
        blocks = [self.adj] * k + [sp.csr_matrix((n, n))]
        graph = sp.block_diag(blocks, format="lil")
        for j, t in enumerate(order):
            for c in self.members[t]:
                graph[j * n + c, (j + 1) * n + c] = 1e-12  # free: one centre serves both
        d = dijkstra(graph.tocsr(), indices=0)
        return float(d[k * n + self.members[order[-1]]].min()) * self.grid.resolution

    def optimum(self, k: int) -> tuple[float, dict]:
        lengths = {o: self.ordered(o) for o in itertools.permutations(range(k))}
        return min(lengths.values()), lengths


def check_tour(grid: Grid, tour: Tour, start, sets):
    """The contract of every tour."""
    pts = tour.points
    np.testing.assert_array_equal(pts[0], start)
    assert polyline_is_free(grid, pts)
    assert tour.length == pytest.approx(polyline_length(pts), rel=1e-12)
    assert sorted(tour.order) == list(range(len(sets)))
    assert [t for s in tour.served for t in s] == list(tour.order)
    at = 0.0
    for leg, served in zip(tour.legs, tour.served, strict=True):
        at += leg.length
        for t in served:
            i, j = leg.goal_cell
            assert sets[t][i, j], f"the goal of a leg serving {t} is not in G_{t}"
            assert tour.first_seen[t] == at
    assert tour.first_seen[tour.order[-1]] == pytest.approx(tour.length, rel=1e-12)


# fmt: off
CASES = [
    # (grid, start, blob centres and radii): sets around pillars, behind the wall stub, and
    # on both sides of the inner wall
    ("pillars", (0.5, 0.5), [((2.4, 1.4), 0.2), ((4.4, 3.4), 0.25), ((1.0, 3.4), 0.2)]),
    ("pillars", (2.5, 2.0), [((4.5, 0.5), 0.2), ((0.6, 3.5), 0.2), ((3.0, 3.4), 0.15),
                             ((4.4, 2.0), 0.2)]),
    ("wall", (1.0, 1.0), [((4.5, 1.0), 0.25), ((2.0, 3.6), 0.2), ((5.5, 3.5), 0.2)]),
    ("wall", (5.0, 0.5), [((1.0, 0.5), 0.2), ((2.6, 2.0), 0.15)]),
]
# fmt: on


@pytest.mark.parametrize("case", range(len(CASES)))
def test_the_shortest_tour_is_the_exact_optimum_over_all_orders(case):
    name, start, blobs = CASES[case]
    grid = GRIDS[name]()
    start = centre(grid, start)
    sets = [blob(grid, xy, r) for xy, r in blobs]
    assert all(s.sum() >= 5 for s in sets)
    exact = ExactTours(grid, start, sets)
    best, by_order = exact.optimum(len(sets))
    tour = shortest_tour(grid, start, sets)
    check_tour(grid, tour, start, sets)
    assert tour.length >= best - ABS_TOL, f"{tour.length} shorter than exact {best}"
    assert tour.length <= best * (1 + REL_TOL) + ABS_TOL, f"{tour.length} > 1 % over {best}"
    # the order it takes is an optimal one (within 1 %)
    assert by_order[tour.order] <= best * (1 + REL_TOL) + ABS_TOL
    # every fixed order: the ordered tour against the exact tour of that order
    for order, length in by_order.items():
        fixed = ordered_tour(grid, start, sets, order)
        check_tour(grid, fixed, start, sets)
        assert fixed.order == order
        assert length - ABS_TOL <= fixed.length <= length * (1 + REL_TOL) + ABS_TOL, order
    # nearest first: the ordered tour in the order of the blobs' distances from S
    targets = np.array([xy for xy, _ in blobs])
    naive = nearest_first_tour(grid, start, sets, targets)
    assert naive.order == nearest_first_order(start, targets)
    assert naive.length >= best - ABS_TOL


@pytest.mark.parametrize("case", range(len(CASES)))
def test_subset_lengths_and_the_greedy_tour_against_the_exact_solver(case):
    """Every subset's tour length against brute force over the subset's orders on the exact
    solver; the full set's entry is the tour's length; the greedy tour is a tour, never shorter
    than the shortest one, each leg to the nearest unserved set."""
    name, start, blobs = CASES[case]
    grid = GRIDS[name]()
    start = centre(grid, start)
    sets = [blob(grid, xy, r) for xy, r in blobs]
    k = len(sets)
    exact = ExactTours(grid, start, sets)
    tour, subsets = shortest_tour_with_subsets(grid, start, sets)
    plain = shortest_tour(grid, start, sets)
    assert tour.points.tobytes() == plain.points.tobytes() and tour.order == plain.order
    assert len(subsets) == 2**k - 1 and subsets[-1] == tour.length
    for mask in range(1, 2**k):
        members = [t for t in range(k) if mask >> t & 1]
        best = min(exact.ordered(o) for o in itertools.permutations(members))
        got = subsets[mask - 1]
        assert best - ABS_TOL <= got <= best * (1 + REL_TOL) + ABS_TOL, (mask, got, best)
        if len(members) == 1:  # one set: the plain shortest path to it
            (t,) = members
            assert got == shortest_tour(grid, start, [sets[t]]).length
    greedy = greedy_tour(grid, start, sets)
    check_tour(grid, greedy, start, sets)
    assert greedy.length >= tour.length - ABS_TOL
    assert greedy.length >= exact.ordered(greedy.order) - ABS_TOL
    left, p = set(range(k)), start
    for leg, served in zip(greedy.legs, greedy.served, strict=True):
        nearest = shortest_path_to_set(grid, p, np.logical_or.reduce([sets[t] for t in left]))
        assert leg.points.tobytes() == nearest.points.tobytes()
        i, j = leg.goal_cell
        assert set(served) == {t for t in left if sets[t][i, j]}
        left -= set(served)
        p = leg.goal_xy
    assert not left


def test_real_candidate_sets_against_the_exact_optimum_over_their_boundaries():
    """Candidate sets of three targets (1,500-3,600 cells each, section 6) around the pillars.
    The reference over all goal centres would take too long; over the sets' boundary cells
    (a cell of G with a 4-neighbour outside it) it is E_b >= E, and E_b <= E + 1.42 K cells (a
    tour through an inner centre crosses the boundary within half a cell diagonal of a boundary
    centre). So the standard implies E_b - 1.42 K cells - ABS_TOL <= tour <= 1.01 E_b."""
    from scipy import ndimage

    from sos_bench.raycast import RayCaster
    from sos_bench.spec import DEFAULT_SPEC
    from sos_bench.visibility import candidate_set

    grid, caster = pillar_grid(), RayCaster.from_scene(pillar_scene())
    start = centre(grid, (0.5, 0.5))
    targets = [(3.05, 2.1, 1.0), (3.95, 1.0, 0.8), (2.15, 3.5, 1.2)]
    sets = [candidate_set(grid, caster, np.array(t), DEFAULT_SPEC) for t in targets]
    assert all(g.sum() > 1000 for g in sets)
    tour = shortest_tour(grid, start, sets)
    check_tour(grid, tour, start, sets)
    boundary = [g & ~ndimage.binary_erosion(g) for g in sets]
    best, _ = ExactTours(grid, start, boundary).optimum(len(sets))
    assert tour.length <= best * (1 + REL_TOL) + ABS_TOL
    assert tour.length >= best - 1.42 * len(sets) * grid.resolution - ABS_TOL
    assert tour.length == pytest.approx(best, rel=1e-3)  # measured: 1e-5


def test_one_target_is_todays_ground_truth_bit_for_bit():
    """K = 1 on episodes of the committed v2 test split: the stored inspection path, its length
    and goal, exactly (and so today's shortest_path_to_set)."""
    from sos_bench.cache import CacheSettings
    from sos_bench.context import SceneContext
    from sos_bench.episodes.io import read_episodes
    from sos_bench.episodes.resolve import load_episode_scene
    from sos_bench.visibility import candidate_set

    episodes, meta = read_episodes(ROOT / "datasets" / "sos-procedural-v2" / "test.parquet")
    scene_id = sorted({e.scene_id for e in episodes})[1]
    chosen = [e for e in episodes if e.scene_id == scene_id][:3]
    context = SceneContext.from_scene(
        load_episode_scene(meta, scene_id), meta.spec, cache=CacheSettings.from_env()
    )
    grid = context.grid
    for e in chosen:
        start = e.start_position[:2]
        goal_set = candidate_set(grid, context.caster, e.target_position, context.spec)
        for tour in (
            shortest_tour(grid, start, [goal_set]),
            ordered_tour(grid, start, [goal_set], [0]),
            nearest_first_tour(grid, start, [goal_set], e.target_position[None]),
            greedy_tour(grid, start, [goal_set]),
            shortest_tour_with_subsets(grid, start, [goal_set])[0],
        ):
            assert tour.points.tobytes() == np.asarray(e.inspection_path).tobytes()
            assert tour.length == e.inspection_path_length
            assert tour.first_seen == (e.inspection_path_length,)
            assert tour.goal_points[0].tobytes() == np.asarray(e.inspection_goal[:2]).tobytes()
            assert tour.order == (0,) and tour.served == ((0,),)
        _, subsets = shortest_tour_with_subsets(grid, start, [goal_set])
        assert subsets == (e.inspection_path_length,)


def test_a_cell_seeing_two_targets_serves_both():
    """G_0 and G_1 each hold a far blob of its own and share a small blob near S: the tour is one
    leg to the shared blob, serving both there."""
    grid = pillar_grid()
    start = centre(grid, (0.5, 2.0))
    shared = blob(grid, (1.6, 2.8), 0.1)
    sets = [blob(grid, (4.5, 0.5), 0.2) | shared, blob(grid, (4.5, 3.5), 0.2) | shared]
    tour = shortest_tour(grid, start, sets)
    check_tour(grid, tour, start, sets)
    assert tour.served == ((0, 1),) and len(tour.legs) == 1
    (i, j), = tour.goal_cells  # fmt: skip
    assert shared[i, j]
    assert tour.first_seen[0] == tour.first_seen[1] == tour.length
    single = shortest_path_to_set(grid, start, shared)
    assert tour.length == pytest.approx(single.length, abs=1e-9)
    best, _ = ExactTours(grid, start, sets).optimum(2)
    assert best - ABS_TOL <= tour.length <= best * (1 + REL_TOL) + ABS_TOL
    # and a fixed order does it too: G_1 is served at the goal of G_0
    assert ordered_tour(grid, start, sets, (1, 0)).served == ((1, 0),)


def test_the_same_input_gives_the_same_bytes():
    grid = wall_grid()
    _, start, blobs = CASES[2]
    start = centre(grid, start)
    sets = [blob(grid, xy, r) for xy, r in blobs]
    a, b = shortest_tour(grid, start, sets), shortest_tour(grid, start, [s.copy() for s in sets])
    assert a.points.tobytes() == b.points.tobytes()
    assert (a.length, a.order, a.served) == (b.length, b.order, b.served)
    assert a.first_seen == b.first_seen
    assert a.goal_points.tobytes() == b.goal_points.tobytes()
    # a graph built once gives the same tour; one of another region is refused
    (r,), (c,) = grid.world_to_cell(start[None])
    island = grid.islands == grid.islands[r, c]
    again = shortest_tour(grid, start, sets, graph=centre_graph(grid, island))
    assert again.points.tobytes() == a.points.tobytes() and again.order == a.order
    with pytest.raises(TourError, match="not the centre graph of the start's island"):
        shortest_tour(grid, start, sets, graph=centre_graph(grid, island & (grid.islands < 0)))


@pytest.mark.parametrize("case", range(len(CASES)))
def test_the_programme_s_fields_give_the_same_nearest_first_and_greedy_tours(case):
    """tour_ground_truth passes shortest_tour_parts' fields to the nearest-first tour (its
    one-target fields) and to the greedy tour (each leg's reach): the same tours bit for bit."""
    name, start, blobs = CASES[case]
    grid = GRIDS[name]()
    start = centre(grid, start)
    sets = [blob(grid, xy, r) for xy, r in blobs]
    targets = np.array([xy for xy, _ in blobs])
    tour, lengths, fields = shortest_tour_parts(grid, start, sets)
    plain = shortest_tour_with_subsets(grid, start, sets)
    assert tour.points.tobytes() == plain[0].points.tobytes() and lengths == plain[1]
    assert len(fields) == 2 ** len(sets) - 1
    for k in range(len(sets)):  # a one-target field: the distance to its set, 0 on it
        assert (fields[1 << k][sets[k] & grid.free] == 0.0).all()
    pairs = [
        (nearest_first_tour(grid, start, sets, targets),
         nearest_first_tour(grid, start, sets, targets, fields=fields)),
        (greedy_tour(grid, start, sets), greedy_tour(grid, start, sets, reach_fields=fields)),
    ]  # fmt: skip
    for a, b in pairs:
        assert a.points.tobytes() == b.points.tobytes()
        assert (a.length, a.order, a.served, a.first_seen) == (b.length, b.order, b.served,
                                                                b.first_seen)  # fmt: skip


def test_seeded_field_in_an_open_room():
    """Values added at the sources, the least over the sources, never shorter than straight and
    at most 0.76 % longer in open space (1 / cos 7.02 deg); exact along the 48 directions."""
    free = np.zeros((40, 60), dtype=bool)
    free[1:-1, 1:-1] = True
    grid = Grid(free, ~free, np.ones_like(free), 0.05, np.zeros(2), 0.0)
    sources = np.zeros_like(free)
    sources[10, 10] = sources[30, 50] = True
    values = np.zeros(free.shape)
    values[30, 50] = 0.4
    d = seeded_distance_field(grid, sources, values)
    again = seeded_distance_field(grid, sources, values, graph=centre_graph(grid, free))
    assert d.tobytes() == again.tobytes()
    rows, cols = np.mgrid[0:40, 0:60]
    straight = np.minimum(
        np.hypot(rows - 10, cols - 10) * 0.05, np.hypot(rows - 30, cols - 50) * 0.05 + 0.4
    )
    assert np.isinf(d[~free]).all()
    ok = free
    assert (d[ok] >= straight[ok] - 1e-12).all()
    assert (d[ok] <= straight[ok] * 1.0076 + 1e-12).all()
    assert d[10, 10] == 0.0 and d[30, 50] == pytest.approx(0.4)
    assert d[10, 30] == pytest.approx(1.0) and d[14, 13] == pytest.approx(0.25)  # (4, 3): 5 cells
    # a source with an infinite value, or none at all, is no source
    values[30, 50] = np.inf
    only = seeded_distance_field(grid, sources, values)
    assert only[30, 50] == pytest.approx(np.hypot(20, 40) * 0.05, rel=0.0076)
    assert np.isinf(seeded_distance_field(grid, np.zeros_like(free), values)).all()


def test_a_blocked_corner_cuts_the_seeded_fields_edges():
    """No edge through a blocked cell or its corner: around a single blocked cell the field is
    the length of a free path."""
    free = np.zeros((12, 12), dtype=bool)
    free[1:-1, 1:-1] = True
    free[5, 5] = False
    grid = Grid(free, ~free, np.ones_like(free), 1.0, np.zeros(2), 0.0)
    sources = np.zeros_like(free)
    sources[4, 4] = True
    d = seeded_distance_field(grid, sources, np.zeros(free.shape))
    assert d[6, 6] > np.hypot(2, 2) + 0.1  # the diagonal through the blocked cell is cut
    assert d[4, 8] == pytest.approx(4.0)


def test_goal_values_zero_are_the_plain_path_and_values_choose_the_goal():
    grid = pillar_grid()
    start = centre(grid, (0.5, 0.5))
    goals = blob(grid, (2.4, 1.4), 0.25) | blob(grid, (0.6, 3.5), 0.2)
    plain = shortest_path_to_set(grid, start, goals)
    zero = shortest_path_to_set(grid, start, goals, goal_values=np.zeros(grid.shape))
    assert zero.length == pytest.approx(plain.length, rel=1e-3)
    # a cost on the nearer blob sends the path to the other one, as brute force says
    values = np.where(blob(grid, (2.4, 1.4), 0.3), 3.0, 0.0)
    far = shortest_path_to_set(grid, start, goals, goal_values=values)
    rows, cols = np.nonzero(goals)
    brute = min(
        shortest_path_to_set(grid, start, np.eye(1, goals.size, r * grid.shape[1] + c, dtype=bool)
                             .reshape(grid.shape)).length + values[r, c]
        for r, c in zip(rows, cols, strict=True)
    )  # fmt: skip
    i, j = far.goal_cell
    assert values[i, j] == 0.0
    assert far.length + values[i, j] == pytest.approx(brute, rel=1e-3)


def test_bad_input_is_refused_in_one_line():
    grid = wall_grid()
    start = centre(grid, (1.0, 1.0))
    good = blob(grid, (4.5, 1.0), 0.2)
    for sets, order, words in [
        ([], None, "1 to 8 goal sets"),
        ([good] * 9, None, "1 to 8 goal sets"),
        ([good[:-1]], None, "bool mask of the grid's shape"),
        ([good.astype(np.int8)], None, "bool mask"),
        ([good, good], (0, 0), "permutation of 0..1"),
    ]:
        with pytest.raises(TourError, match=words) as info:
            if order is None:
                shortest_tour(grid, start, sets)
            else:
                ordered_tour(grid, start, sets, order)
        assert "\n" not in str(info.value)
    with pytest.raises(PointNotFreeError):
        shortest_tour(grid, (3.0, 1.0), [good])  # inside the wall
    with pytest.raises(TourError, match=r"\[K, 2\]"):
        nearest_first_order(start, [1.0, 2.0])
    # an empty set, or one in another island: no tour
    assert shortest_tour(grid, start, [good, np.zeros_like(good)]) is None
