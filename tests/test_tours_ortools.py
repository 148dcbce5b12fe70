"""The shortest tour of generated tour episodes on real buildings against an independent solver:
OR-Tools routing over sampled viewpoints of each G_k (docs/spec.md section 17, issue 29).

For each episode (``TourSampler.sample``, the generator's own function: its stored
``tour_length`` is the ground truth checked), M cell centres are drawn from each G_k's boundary
(its cells with a 4-neighbour outside it: a path enters G_k there) within L of S, L the stored
length, by a seeded numpy Generator: half by farthest-point sampling from a random first cell,
so the boundary is covered, half uniform. The exact shortest distances between S and every
sample are those of the test-only exact polygon solver (extremitypathfinder's visibility graph,
``ExactTours`` of tests/test_tours.py: independent of our fields). OR-Tools then solves the open
tour from S visiting one sample of every G_k: one routing node per (sample, target whose G_k
holds it), one disjunction per target (exactly one of its nodes is visited; a sample in two sets
is two nodes at distance zero, so it may serve both), an end depot reached at cost zero from
every node (the path is open). Distances in micrometres; guided local search stopped by a
solution limit (deterministic). Its length is an upper bound on the optimum, so

    stored tour_length <= 1.01 * OR-Tools' length  (+ ABS_TOL),

and OR-Tools' length is checked against the optimum over the same samples by brute force over
the K! orders (so the bound is as tight as the samples allow). A lower bound that is cheap: the
stored tour is never shorter than the exact shortest path through its own goals in its order.

The solver sees only the cells whose centres lie within L + 1 cell of S and the samples within L
of S: a tour shorter than L stays within L of S, so if OR-Tools' optimum over the whole island
were below L / 1.01 it is found in the crop too, and the inequality is the same one (the exact
path through our own goals, at most L long, stays in the crop as well).

Measured (ours / OR-Tools; M = 12): depot K = 3, 4: 0.972, 1.000; intel K = 2, 4: 0.981,
0.969 (and, left out for time, depot K = 2: 0.936, intel K = 3: 1.0001). Ours equals the exact
path through its own goals to 1e-15 m in all four. With ours inflated by 2 % three of the four
fail. About 21 s of CPU, half of it sampling the episodes. ortools is a test dependency, imported
plainly: without it the file fails, never skips.
"""

from __future__ import annotations

import functools
import itertools
from pathlib import Path

import numpy as np
import pytest
from ortools.constraint_solver import pywrapcp, routing_enums_pb2
from scipy import ndimage
from scipy.sparse.csgraph import dijkstra
from test_tours import ExactTours

from sos_bench.cache import CacheSettings
from sos_bench.context import SceneContext
from sos_bench.episodes.tour_sampling import TourSampler, TourSamplingParameters
from sos_bench.grid import Grid
from sos_bench.visibility import candidate_set

ROOT = Path(__file__).resolve().parents[1]
REL_TOL = 0.01
ABS_TOL = 1e-4
"""m: the exact polygon is shrunk by 1e-4 cell (tests/test_tours.py)."""
SAMPLES = 12
"""Viewpoints drawn from each G_k."""
UNITS = 1e6
"""OR-Tools' integer distances: micrometres."""

SOLUTION_LIMIT = 50
"""Guided local search stops after this many solutions (OR-Tools matched brute force from 20)."""
BUILDINGS = ["nav2_depot/depot.yaml", "intel_research_lab/intel.yaml"]
PARAMS = TourSamplingParameters(
    targets=(2, 3, 4),
    max_distance=5.0,
    min_tour_length_per_target=0.0,
    max_tour_length_per_target=2.5,
    max_attempts=20,
)
"""Targets near S and short tours: the exact solver's crop stays a few hundred corners."""


@functools.cache
def sampler(scene: str) -> tuple[SceneContext, TourSampler]:
    """The building's context and tour sampler (its centre graphs built once)."""
    path = ROOT / "scenes" / scene
    assert path.exists(), f"{path} is missing (the real buildings ship in scenes/)"
    ctx = SceneContext.load(str(path), cache=CacheSettings.from_env())
    return ctx, TourSampler(ctx.scene, ctx.grid, PARAMS, ctx.spec, ctx.caster)


def crop(grid: Grid, centre_xy: np.ndarray, radius: float) -> Grid:
    """The free cells whose centres lie within ``radius`` of centre_xy, as a grid of their
    bounding box (the rest blocked)."""
    lo = np.floor((centre_xy - radius - grid.origin) / grid.resolution).astype(int)
    hi = np.ceil((centre_xy + radius - grid.origin) / grid.resolution).astype(int) + 1
    (c0, r0), (c1, r1) = np.maximum(lo, 0), np.minimum(hi, grid.shape[::-1])
    rows, cols = np.mgrid[r0:r1, c0:c1]
    near = np.hypot(*(grid.cell_centers(rows.ravel(), cols.ravel()) - centre_xy).T) <= radius
    free = grid.free[r0:r1, c0:c1] & near.reshape(rows.shape)
    origin = grid.origin + np.array([c0, r0]) * grid.resolution
    return Grid(free, ~free, np.ones_like(free), grid.resolution, origin, grid.floor_height)


def spread_samples(rng: np.random.Generator, cells: np.ndarray, m: int) -> np.ndarray:
    """m distinct rows of cells [N, 2] (all when N <= m): half by farthest-point sampling from a
    random first cell, the rest uniform among those left."""
    if len(cells) <= m:
        return cells
    chosen = [int(rng.integers(len(cells)))]
    d = np.hypot(*(cells - cells[chosen[0]]).T)
    while len(chosen) < (m + 1) // 2:
        chosen.append(int(np.argmax(d)))
        d = np.minimum(d, np.hypot(*(cells - cells[chosen[-1]]).T))
    rest = np.setdiff1d(np.arange(len(cells)), chosen)
    chosen += [int(i) for i in rng.choice(rest, m - len(chosen), replace=False)]
    return cells[np.sort(chosen)]


def ortools_tour(dist: np.ndarray, groups: list[list[int]]) -> tuple[int, list[int]]:
    """The open tour from node 0 visiting one node of every group (dist: int64 [N, N], nodes
    1..N-1): (its length, the nodes visited in order). Node N is the end depot."""
    n = len(dist) + 1
    manager = pywrapcp.RoutingIndexManager(n, 1, [0], [n - 1])
    routing = pywrapcp.RoutingModel(manager)

    def cost(i: int, j: int) -> int:
        a, b = manager.IndexToNode(i), manager.IndexToNode(j)
        return 0 if b == n - 1 or a == n - 1 else int(dist[a, b])

    routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitCallback(cost))
    for group in groups:
        routing.AddDisjunction([manager.NodeToIndex(v) for v in group])  # exactly one
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    params.solution_limit = SOLUTION_LIMIT
    params.time_limit.FromSeconds(30)  # a guard only: the solution limit ends the search
    solution = routing.SolveWithParameters(params)
    assert solution is not None, "OR-Tools found no tour"
    index, nodes = routing.Start(0), []
    while not routing.IsEnd(index):
        index = solution.Value(routing.NextVar(index))
        nodes.append(manager.IndexToNode(index))
    return int(solution.ObjectiveValue()), nodes[:-1]


def brute_force(dist: np.ndarray, groups: list[list[int]]) -> int:
    """The same optimum by every order of the groups and a layered least-cost pass."""
    best = None
    for order in itertools.permutations(range(len(groups))):
        at = dist[0, groups[order[0]]]
        for a, b in itertools.pairwise(order):
            at = (at[:, None] + dist[np.ix_(groups[a], groups[b])]).min(axis=0)
        best = int(at.min()) if best is None else min(best, int(at.min()))
    assert best is not None
    return best


EPISODES = [(BUILDINGS[0], 3), (BUILDINGS[0], 4), (BUILDINGS[1], 2), (BUILDINGS[1], 4)]
"""K = 2..4 on both buildings; four episodes keep the file near 20 s (sampling them is half)."""


@pytest.mark.parametrize(("scene", "k"), EPISODES)
def test_the_stored_tour_is_within_1_percent_of_ortools_over_sampled_viewpoints(scene, k):
    ctx, tours = sampler(scene)
    grid = ctx.grid
    e = tours.sample(f"{ctx.scene.scene_id}:{k}", "custom", 29 + k, k)
    start = e.start_position[:2]
    sets = [candidate_set(grid, ctx.caster, t, ctx.spec) for t in e.target_positions]
    assert tuple(int(g.sum()) for g in sets) == e.visible_cell_counts
    length = e.tour_length
    # the samples: cells of each G_k within L of S
    rng = np.random.default_rng(2900 + k)
    samples = []
    for g in sets:
        cells = np.argwhere(g & ~ndimage.binary_erosion(g))
        cells = cells[np.hypot(*(grid.cell_centers(*cells.T) - start).T) <= length]
        assert len(cells) > 0, "our tour's goal lies within L of S"
        samples.append(spread_samples(rng, cells, SAMPLES))
    goals = np.array(e.tour_goals)
    goal_cells = np.stack(grid.world_to_cell(goals), axis=1)
    # exact distances between S, every sample and our goals, in the crop
    small = crop(grid, start, length + grid.resolution)
    offset = np.round((small.origin - grid.origin) / grid.resolution).astype(int)[::-1]
    points = np.zeros(small.shape, dtype=bool)
    for cells in [*samples, goal_cells]:
        points[tuple((cells - offset).T)] = True
    exact = ExactTours(small, start, [points])
    (sr,), (sc,) = small.world_to_cell(start[None])
    rows, cols = np.nonzero(points & (small.islands == small.islands[sr, sc]))
    cell_ids = zip(rows + offset[0], cols + offset[1], strict=True)
    index = {(r, c): 1 + i for i, (r, c) in enumerate(cell_ids)}  # 0: S
    assert len(index) == len(exact.members[0])
    sources = [0, *exact.members[0]]
    d = dijkstra(exact.adj, indices=sources)[:, sources] * grid.resolution
    # lower bound: the exact path through our own goals, in our order
    ids = [0, *(index[tuple(c)] for c in goal_cells)]
    through = sum(d[a, b] for a, b in itertools.pairwise(ids))
    assert length >= through - ABS_TOL, f"{length} shorter than the exact {through}"
    # OR-Tools over the samples: one node per (sample, target whose set holds it)
    cells = np.unique(np.concatenate(samples), axis=0)
    node_point, groups = [0], []
    for t, g in enumerate(sets):
        group = []
        for r, c in cells:
            if g[r, c] and (r, c) in index:  # not in the crop's S island: farther than L
                group.append(len(node_point))
                node_point.append(index[(r, c)])
        assert group, f"no sample of G_{t} reachable in the crop"
        groups.append(group)
    dist = np.rint(d[np.ix_(node_point, node_point)] * UNITS)
    assert np.isfinite(dist).all()
    dist = dist.astype(np.int64)
    upper, visited = ortools_tour(dist, groups)
    assert upper == brute_force(dist, groups), "OR-Tools missed the optimum over the samples"
    served = sorted(t for t, group in enumerate(groups) for v in visited if v in group)
    assert served == list(range(k)), "one node of every target's group"
    upper_m = upper / UNITS
    ratio = length / upper_m
    print(
        f"{scene} K={k}: ours {length:.4f} m, OR-Tools {upper_m:.4f} m, ratio {ratio:.4f}, "
        f"exact through our goals {through:.4f} m"
    )
    assert length <= upper_m * (1 + REL_TOL) + ABS_TOL, f"{length} > 1 % over OR-Tools {upper_m}"
