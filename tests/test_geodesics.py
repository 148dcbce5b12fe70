"""Geodesics: the segment test, distance fields and any-angle shortest paths (Alg. 1).

Hand-computed cases on grids built directly, properties on random grids, and an exact check
against extremitypathfinder (Euclidean shortest paths in the polygon of free cells) on crops of
real buildings. extremitypathfinder and shapely are test dependencies (`make test` installs
them): imported plainly, so that a missing one fails the file instead of skipping the checks.
"""

from __future__ import annotations

import itertools
import math

import extremitypathfinder as epf
import numpy as np
import pytest
import shapely
from scipy import ndimage
from shapely.geometry import LineString, box
from shapely.geometry.polygon import orient
from shared_scenes import SCENES

from sos_bench.freespace import polyline_is_free, segment_is_free, segments_are_free
from sos_bench.geodesics import (
    PathResult,
    PointNotFreeError,
    distance_field,
    geodesic_distance,
    polyline_length,
    shortest_path,
    shortest_path_to_set,
)
from sos_bench.grid import Grid

RES = 0.05


def make_grid(free, resolution=RES, origin=(0.0, 0.0)) -> Grid:
    free = np.asarray(free, dtype=bool)
    return Grid(
        free=free,
        occupied=~free,
        floor=np.ones_like(free),
        resolution=float(resolution),
        origin=np.asarray(origin, dtype=np.float64),
        floor_height=0.0,
    )


def dense_samples(points, step=0.01):
    """Points every ``step`` m along a polyline (both ends of every segment included)."""
    pts = np.asarray(points, dtype=np.float64)
    out = [pts[:1]]
    for a, b in itertools.pairwise(pts):
        n = max(1, math.ceil(np.linalg.norm(b - a) / step))
        t = np.linspace(0.0, 1.0, n + 1)[1:, None]
        out.append(a + (b - a) * t)
    return np.concatenate(out)


def check_path(grid, res: PathResult, start, goal=None):
    """The contract of every returned path."""
    assert isinstance(res, PathResult)
    pts = res.points
    assert pts.dtype == np.float64 and pts.ndim == 2 and pts.shape[1] == 2 and len(pts) >= 2
    np.testing.assert_array_equal(pts[0], np.asarray(start, dtype=np.float64))
    np.testing.assert_array_equal(pts[-1], res.goal_xy)
    if goal is not None:
        np.testing.assert_array_equal(res.goal_xy, np.asarray(goal, dtype=np.float64))
    assert res.length == pytest.approx(polyline_length(pts), rel=1e-12, abs=1e-12)
    assert tuple(int(v) for v in grid.world_to_cell(res.goal_xy)) == res.goal_cell
    for a, b in itertools.pairwise(pts):
        assert segment_is_free(grid, a, b)
    assert polyline_is_free(grid, pts)
    assert grid.is_free(dense_samples(pts)).all()


def room(h, w):
    """An h x w grid whose border ring of cells is blocked."""
    free = np.zeros((h, w), dtype=bool)
    free[1:-1, 1:-1] = True
    return free


# ---------------------------------------------------------------------------------------------
# the segment test


def lattice_grid():
    """6 x 6 cells of 1 m, border blocked, and the blocked cell (2, 2) = [2, 3] x [2, 3]."""
    free = room(6, 6)
    free[2, 2] = False
    return make_grid(free, resolution=1.0)


def test_segment_through_a_blocked_cells_corner_is_not_free():
    g = lattice_grid()
    # anti-diagonal through the corner (3, 3) of the blocked cell, from cell (3, 2) to (2, 3)
    assert not segment_is_free(g, (2.5, 3.5), (3.5, 2.5))
    assert segment_is_free(g, (2.5, 3.5 + 1e-6), (3.5 + 1e-6, 2.5))
    # diagonal through the corner (2, 2): from cell (1, 1) towards cell (2, 2) itself
    assert not segment_is_free(g, (1.5, 1.5), (2.0, 2.0))
    assert segment_is_free(g, (1.5, 1.5), (2.0 - 1e-6, 2.0 - 1e-6))


def test_segment_along_a_blocked_cells_edge_is_not_free():
    g = lattice_grid()
    assert not segment_is_free(g, (3.0, 1.5), (3.0, 4.5))  # along x = 3, right edge
    assert segment_is_free(g, (3.0 + 1e-6, 1.5), (3.0 + 1e-6, 4.5))
    assert not segment_is_free(g, (1.5, 2.0), (4.5, 2.0))  # along y = 2, bottom edge
    assert segment_is_free(g, (1.5, 2.0 - 1e-6), (4.5, 2.0 - 1e-6))
    # along the grid's blocked border ring: the inner face x = 1 touches it
    assert not segment_is_free(g, (1.0, 1.5), (1.0, 4.5))


def test_points_and_endpoints():
    g = lattice_grid()
    assert segment_is_free(g, (1.5, 1.5), (1.5, 1.5))  # a point inside a free cell
    assert not segment_is_free(g, (2.5, 2.5), (2.5, 2.5))  # inside the blocked cell
    assert not segment_is_free(g, (2.0, 2.5), (2.0, 2.5))  # on its border x = 2
    assert segment_is_free(g, (2.0, 1.5), (2.0, 1.5))  # on a border of free cells only
    assert segment_is_free(g, (2.0, 1.5), (2.0, 1.5)) is True  # a plain bool
    assert not segment_is_free(g, (1.5, 1.5), (2.5, 2.0))  # ends on the blocked border
    assert not segment_is_free(g, (1.5, 1.5), (7.0, 1.5))  # leaves the grid
    assert not segment_is_free(g, (-1.0, 1.5), (1.5, 1.5))
    assert segment_is_free(g, (1.5, 1.5), (4.5, 1.5))


def test_vectorised_variant_matches_the_scalar_test():
    rng = np.random.default_rng(3)
    free = rng.random((40, 50)) > 0.08
    g = make_grid(free, origin=(-1.3, 2.1))
    a = rng.uniform(g.extent[0], g.extent[1], size=(300, 2))
    b = rng.uniform(g.extent[0], g.extent[1], size=(300, 2))
    vec = segments_are_free(g, a, b)
    assert vec.dtype == bool and vec.shape == (300,)
    assert list(vec) == [segment_is_free(g, p, q) for p, q in zip(a, b, strict=True)]
    one = segments_are_free(g, a[0], b)  # one start, many ends
    assert list(one) == [segment_is_free(g, a[0], q) for q in b]


def random_blocks(rng, h, w, n_blocks, max_side):
    free = room(h, w)
    for _ in range(n_blocks):
        i, j = rng.integers(0, h), rng.integers(0, w)
        free[i : i + rng.integers(1, max_side + 1), j : j + rng.integers(1, max_side + 1)] = False
    return free


def test_segment_test_against_dense_sampling_and_exact_geometry():

    rng = np.random.default_rng(7)
    free = random_blocks(rng, 200, 200, 120, 6)
    origin = np.array([-3.0, 1.5])
    g = make_grid(free, origin=origin)
    # blocked squares in cell units, with the outside of the grid as a frame
    bi, bj = np.nonzero(~free)
    blocked = shapely.unary_union(
        [box(j, i, j + 1, i + 1) for i, j in zip(bi, bj, strict=True)]
        + [box(-5, -5, 205, 0), box(-5, 200, 205, 205), box(-5, -5, 0, 205), box(200, -5, 205, 205)]
    )
    n = 1500
    a = rng.uniform(1.0, 199.0, size=(n, 2))
    ang = rng.uniform(0, 2 * np.pi, n)
    length = rng.uniform(7.0, 200.0, n)  # 0.35 .. 10 m
    b = a + np.column_stack([np.cos(ang), np.sin(ang)]) * length[:, None]
    b = np.clip(b, 0.5, 199.5)
    # some exactly axis-aligned and exactly diagonal segments through lattice lines and corners
    k = 300
    a[:k] = np.floor(a[:k]) + rng.choice([0.0, 0.5], size=(k, 2))
    b[:k] = a[:k] + rng.integers(-60, 61, size=(k, 1)) * rng.choice(
        [[1, 0], [0, 1], [1, 1], [1, -1], [2, 1]], size=k
    )
    b[:k] = np.clip(b[:k], 0.5, 199.5)
    ours = segments_are_free(g, origin + a * RES, origin + b * RES)
    # brute force: samples every 0.002 cell, the cell holding each
    brute = np.ones(n, dtype=bool)
    for s in range(n):
        m = int(np.ceil(np.abs(b[s] - a[s]).max() / 0.002)) + 1
        p = a[s] + (b[s] - a[s]) * np.linspace(0, 1, m)[:, None]
        brute[s] = free[np.floor(p[:, 1]).astype(int), np.floor(p[:, 0]).astype(int)].all()
    assert not (ours & ~brute).any(), "a segment through a blocked cell was declared free"
    # exact: free iff the segment keeps a positive distance from every blocked square
    dist = np.array(
        [
            blocked.distance(LineString([a[s], b[s]]))
            if np.any(a[s] != b[s])
            else blocked.distance(shapely.Point(a[s]))
            for s in range(n)
        ]
    )
    assert np.array_equal(ours, dist > 1e-7)
    assert ours.sum() > 200 and (~ours).sum() > 200  # both outcomes exercised
    assert (dist[:k] == 0).sum() > 20  # incl. touching lattice lines / corners


# ---------------------------------------------------------------------------------------------
# hand-computed paths


def test_empty_room_is_a_straight_line():
    g = make_grid(room(62, 82), origin=(-1.0, 0.5))  # 4 x 3 m inside
    s, t = (-0.73, 0.81), (2.88, 3.41)
    r = shortest_path(g, s, t)
    check_path(g, r, s, t)
    assert len(r.points) == 2
    assert r.length == pytest.approx(math.hypot(2.88 + 0.73, 3.41 - 0.81), abs=1e-12)
    assert geodesic_distance(g, s, t) == r.length
    assert r.goal_cell == tuple(int(v) for v in g.world_to_cell(np.array(t)))


def wall_with_gap():
    """4 x 4 m room (80 x 80 cells, border blocked); wall y in [1.9, 2.1] for x < 3.0."""
    free = room(80, 80)
    free[38:42, :60] = False
    return make_grid(free)


def test_wall_with_gap_detours_around_the_wall_end():
    g = wall_with_gap()
    s, t = (1.025, 1.025), (1.2, 3.3)  # s at a cell centre, where the field is sampled
    r = shortest_path(g, s, t)
    check_path(g, r, s, t)
    c1, c2 = np.array([3.0, 1.9]), np.array([3.0, 2.1])  # the wall end's two corners
    exact = np.linalg.norm(c1 - s) + 0.2 + np.linalg.norm(t - c2)
    assert exact <= r.length <= exact + 1e-3
    assert len(r.points) == 4
    np.testing.assert_allclose(r.points[1], c1, atol=1e-3)
    np.testing.assert_allclose(r.points[2], c2, atol=1e-3)
    # the reverse direction has the same length
    assert geodesic_distance(g, t, s) == pytest.approx(r.length, abs=1e-9)
    # the FMM field agrees with the path; wrapping 180 degrees around a wall end is its worst
    # case (about 1.3 cells long, 1.4 % here)
    d = distance_field(g, t)
    i, j = g.world_to_cell(np.array(s))
    assert r.length - 1e-9 <= d[i, j] <= r.length * 1.02


def test_l_shaped_corridor():
    # corridor 1: y in [0.5, 1.5], x in [0.5, 4.5]; corridor 2: x in [3.5, 4.5], y up to 4.5
    free = np.zeros((100, 100), dtype=bool)
    free[10:30, 10:90] = True
    free[10:90, 70:90] = True
    g = make_grid(free)
    s, t = (0.7, 1.3), (4.2, 4.3)
    r = shortest_path(g, s, t)
    check_path(g, r, s, t)
    inner = np.array([3.5, 1.5])
    exact = np.linalg.norm(inner - s) + np.linalg.norm(t - inner)
    assert exact <= r.length <= exact + 1e-3
    assert len(r.points) == 3
    np.testing.assert_allclose(r.points[1], inner, atol=1e-3)


def test_unreachable_goal_in_another_island():
    free = room(60, 100)
    free[:, 49:51] = False  # a full wall: two islands
    g = make_grid(free)
    s, t = (1.0, 1.0), (4.0, 2.0)
    assert shortest_path(g, s, t) is None
    assert geodesic_distance(g, s, t) == math.inf
    goal = np.zeros_like(free)
    goal[20:25, 70:75] = True
    assert shortest_path_to_set(g, s, goal) is None
    d = distance_field(g, goal)
    assert np.isinf(d[:, :50]).all() and np.isfinite(d[1:-1, 51:-1]).all()
    # an empty goal set is unreachable too; the start's own island is still searched
    assert shortest_path_to_set(g, s, np.zeros_like(free)) is None
    goal[10, 10] = True
    r = shortest_path_to_set(g, s, goal)
    assert r is not None and r.goal_cell == (10, 10)


def test_cells_touching_only_at_a_corner_are_not_connected():
    free = np.zeros((20, 20), dtype=bool)
    free[2:10, 2:10] = True
    free[10:18, 10:18] = True  # meets the first square only at the point (0.5, 0.5)
    g = make_grid(free)
    assert shortest_path(g, (0.3, 0.3), (0.7, 0.7)) is None
    assert not segment_is_free(g, (0.45, 0.45), (0.55, 0.55))


def test_start_outside_the_navigable_grid_raises():
    g = wall_with_gap()
    with pytest.raises(PointNotFreeError, match="start"):
        shortest_path(g, (1.0, 2.0), (1.0, 3.0))  # inside the wall
    with pytest.raises(PointNotFreeError, match="goal"):
        shortest_path(g, (1.0, 1.0), (9.0, 3.0))  # outside the grid
    with pytest.raises(PointNotFreeError):
        shortest_path(g, (1.0, 1.9), (1.0, 1.0))  # on the wall's border
    with pytest.raises(PointNotFreeError):
        shortest_path_to_set(g, (0.02, 1.0), g.free)  # in the blocked border ring
    with pytest.raises(PointNotFreeError):
        distance_field(g, (1.0, 2.0))


def test_start_anywhere_in_a_cell_and_goal_set_ends_at_a_cell_centre():
    g = wall_with_gap()
    goal = np.zeros_like(g.free)
    goal[60:64, 20:24] = True  # x in [1.0, 1.2], y in [3.0, 3.2]
    s = (1.0137, 1.0421)
    r = shortest_path_to_set(g, s, goal)
    check_path(g, r, s)
    assert goal[r.goal_cell]
    np.testing.assert_allclose(r.goal_xy, g.cell_centers(*r.goal_cell), atol=1e-12)
    assert r.goal_cell == (60, 23)  # the nearest corner of the goal block
    c1, c2 = np.array([3.0, 1.9]), np.array([3.0, 2.1])
    exact = np.linalg.norm(c1 - s) + 0.2 + np.linalg.norm(r.goal_xy - c2)
    assert exact <= r.length <= exact + 1e-3
    # the start inside the goal set: the nearest goal centre
    r = shortest_path_to_set(g, (1.112, 3.108), goal)
    assert r.goal_cell == (62, 22) and r.length == pytest.approx(math.hypot(0.013, 0.017))
    # a precomputed field gives the same answer
    field = distance_field(g, goal)
    r2 = shortest_path_to_set(g, s, goal, field=field)
    assert r2.goal_cell == (60, 23)


# ---------------------------------------------------------------------------------------------
# distance fields


def test_distance_field_of_a_point_in_an_empty_room():
    g = make_grid(room(102, 102), origin=(5.0, -2.0))
    p = np.array([7.513, 0.488])
    d = distance_field(g, p)
    assert d.dtype == np.float64 and d.shape == g.shape
    assert np.isinf(d[~g.free]).all() and np.isfinite(d[g.free]).all()
    rows, cols = np.nonzero(g.free)
    euclid = np.linalg.norm(g.cell_centers(rows, cols) - p, axis=1)
    err = d[rows, cols] - euclid
    far = euclid > 0.5
    assert np.median(np.abs(err[far]) / euclid[far]) < 0.002
    assert np.abs(err).max() < 0.5 * RES  # never off by half a cell
    near = euclid < 2 * RES
    np.testing.assert_allclose(d[rows, cols][near], euclid[near], atol=1e-12)


def test_distance_field_of_a_set_and_its_zeros():
    g = wall_with_gap()
    src = np.zeros_like(g.free)
    src[60:70, 10:15] = True
    src[0, 0] = True  # not free: ignored
    d = distance_field(g, src)
    assert (d[src & g.free] == 0).all() and np.isinf(d[0, 0])
    assert (d[g.free & ~src] > 0).all()
    # below the wall, compare with the hand-computed detour around the wall end (the FMM is
    # about 1.3 cells long after wrapping 180 degrees around it)
    c2 = np.array([3.0, 2.1])
    corner_to_set = np.linalg.norm(c2 - g.cell_centers(60, 14))
    for x, y in [(1.0, 1.0), (2.0, 0.5), (0.3, 1.6)]:
        i, j = g.world_to_cell(np.array([x, y]))
        c = g.cell_centers(i, j)
        exact = np.linalg.norm(c - [3.0, 1.9]) + 0.2 + corner_to_set
        assert exact - RES <= d[i, j] <= exact * 1.02
    with pytest.raises(ValueError):
        distance_field(g, np.zeros((3, 3), dtype=bool))


def blocky_grid(rng, h=140, w=170):
    """Random blocks and thin walls with gaps: passages, corners and cells cut off."""
    free = room(h, w)
    for _ in range(40):
        i, j = rng.integers(1, h - 1), rng.integers(1, w - 1)
        free[i : i + rng.integers(1, 12), j : j + rng.integers(1, 12)] = False
    free[rng.integers(10, h - 10), 1 : w - 20] = False
    free[1 : h - 15, rng.integers(10, w - 10)] = False
    return make_grid(free)


def test_a_limited_point_field_in_its_box_is_the_whole_march_bit_for_bit(monkeypatch):
    """marching.point_field_in_box (the box around p, its own component) gives the field of
    the march over the whole island, bit for bit, or None; distance_field falls back to the
    whole march when it is None (a box too tight for the limit)."""
    from sos_bench import geodesics as geo
    from sos_bench import marching

    rng = np.random.default_rng(5)
    checked = 0
    for trial in range(6):
        g = blocky_grid(rng)
        gd = geo._GridData(g)
        rows, cols = np.nonzero(g.free)
        for _ in range(25):
            k = rng.integers(len(rows))
            p = np.array([cols[k] + 0.5, rows[k] + 0.5])
            if trial % 2:
                p = p + rng.uniform(-0.45, 0.45, 2)
            limit = float(rng.uniform(3.0, 90.0))
            island = gd.labels == gd.labels[rows[k], cols[k]]
            whole = marching.point_field_on(g, p, island, (0, gd.h, 0, gd.w), limit)[0]
            boxed = marching.point_field_in_box(g, p, limit)
            assert boxed is not None
            assert np.array_equal(boxed, whole)
            # every value the limited march gives is the unlimited march's (a cell below the
            # limit can be left inf: the second-order march is not monotone at its end)
            full = marching.point_field_on(g, p, island, (0, gd.h, 0, gd.w), np.inf)[0]
            finite = np.isfinite(whole)
            assert np.array_equal(whole[finite], full[finite])
            assert (full[~finite] >= limit - 2.0).all()
            checked += 1
    assert checked == 150
    # a box of no margin: the march reaches its border, the box is refused, the field is the same
    monkeypatch.setattr(marching, "BOX_PAD", -6)
    g = make_grid(room(120, 120))
    gd = geo._GridData(g)
    p = np.array([60.5, 60.5])
    assert marching.point_field_in_box(g, p, 30.0) is None
    island = gd.labels == gd.labels[60, 60]
    whole = marching.point_field_on(g, p, island, (0, 120, 0, 120), 30.0)[0]
    assert np.array_equal(geo._point_field_cells(gd, p, limit=30.0), whole)
    assert np.isfinite(whole).sum() > 2000


def test_a_path_search_given_its_length_s_guess_returns_the_same_path():
    """shortest_path and shortest_path_to_set with ``reach`` (a guess of the length: right,
    too short, too long) march a limited field and return the path of the whole field, bit
    for bit; a guess far too short falls back to the whole island."""
    from sos_bench import geodesics as geo

    rng = np.random.default_rng(11)
    limited = [0, 0]
    real = geo._descend

    def counting(*args, **kwargs):
        out = real(*args, **kwargs)
        if np.isfinite(kwargs.get("limit", np.inf)):
            limited[out is None] += 1
        return out

    geo._descend = counting
    try:
        for _ in range(3):
            g = blocky_grid(rng)
            rows, cols = np.nonzero(g.free)
            for _ in range(12):
                a, b = rng.integers(len(rows), size=2)
                s = g.cell_centers(rows[a], cols[a]) + rng.uniform(-0.02, 0.02, 2)
                t = g.cell_centers(rows[b], cols[b])
                whole = shortest_path(g, s, t)
                goals = np.zeros_like(g.free)
                goals[max(rows[b] - 8, 0) : rows[b] + 8, max(cols[b] - 5, 0) : cols[b] + 9] = True
                whole_set = shortest_path_to_set(g, s, goals)
                for factor in (1.0, 0.97, 1.3, 0.3):
                    guess = None if whole is None else whole.length * factor
                    got = shortest_path(g, s, t, reach=guess)
                    got_set = shortest_path_to_set(g, s, goals, reach=guess)
                    for x, y in ((whole, got), (whole_set, got_set)):
                        assert (x is None) == (y is None)
                        if x is not None:
                            assert np.array_equal(x.points, y.points)
                            assert x.length == y.length and x.goal_cell == y.goal_cell
    finally:
        geo._descend = real
    assert limited[0] > 50 and limited[1] > 10  # both ways taken


# ---------------------------------------------------------------------------------------------
# Alg. 1 on random grids


@pytest.mark.parametrize("seed", range(6))
def test_path_to_a_set_is_the_nearest_single_goal(seed):
    rng = np.random.default_rng(100 + seed)
    free = random_blocks(rng, 70, 90, 25, 12)
    g = make_grid(free, origin=(rng.uniform(-5, 5), rng.uniform(-5, 5)))
    lab = ndimage.label(free)[0]
    main = lab == np.argmax(np.bincount(lab.ravel())[1:]) + 1
    rows, cols = np.nonzero(main)
    k = rng.integers(len(rows))
    start = g.cell_centers(rows[k], cols[k]) + rng.uniform(-0.02, 0.02, 2)
    # a goal set: scattered cells of the main island and of other islands, and a small blob
    goal = np.zeros_like(free)
    pick = rng.choice(len(rows), size=25, replace=False)
    goal[rows[pick], cols[pick]] = True
    goal[rng.integers(70), rng.integers(90)] = True
    goal &= free
    r = shortest_path_to_set(g, start, goal)
    check_path(g, r, start)
    assert goal[r.goal_cell]
    singles = {}
    for i, j in zip(*np.nonzero(goal & main), strict=True):
        singles[(i, j)] = shortest_path(g, start, g.cell_centers(i, j)).length
    best = min(singles.values())
    assert r.length == pytest.approx(best, rel=0.005, abs=1e-3)
    assert singles[r.goal_cell] == pytest.approx(r.length, rel=0.005, abs=1e-3)
    # the set field answers for every start: it is the minimum of the point fields, within 1 %
    d_set = distance_field(g, goal)
    i0, j0 = g.world_to_cell(start)
    assert d_set[i0, j0] == pytest.approx(best, rel=0.01, abs=RES)


# ---------------------------------------------------------------------------------------------
# exact Euclidean shortest paths on real buildings


def exact_environment(island: np.ndarray):
    """extremitypathfinder environment on the polygon of free cells (cell units): the union of
    the free cell squares on the integer lattice, shrunk by 1e-4 cell so that cells touching at a
    corner do not connect (the grid's rule) and the solver's matrices stay regular. The vertices
    are then jittered by up to 2e-5 cell: on the exact lattice a segment can run along edges
    through two obstacles' touching corners, which the solver takes for visible."""
    boxes = []
    for i in range(island.shape[0]):
        edges = np.diff(np.concatenate([[0], island[i].astype(np.int8), [0]]))
        boxes += [
            box(a, i, b, i + 1)
            for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True)
        ]
    poly = shapely.unary_union(boxes).buffer(-1e-4, join_style="mitre")
    if poly.geom_type != "Polygon":
        poly = max(poly.geoms, key=lambda p: p.area)
    poly = orient(poly, 1.0)  # boundary counter-clockwise, holes clockwise
    rng = np.random.default_rng(0)

    def jitter(ring):
        return np.asarray(ring.coords[:-1]) + rng.uniform(-2e-5, 2e-5, (len(ring.coords) - 1, 2))

    outer, holes = jitter(poly.exterior), [jitter(h) for h in poly.interiors]
    assert shapely.Polygon(outer, holes).is_valid
    env = epf.PolygonEnvironment()
    env.store(outer, holes)
    return env


def reflex_corner_count(free):
    b = np.pad(~free, 1, constant_values=True)
    return int(((b[:-1, :-1].astype(int) + b[:-1, 1:] + b[1:, :-1] + b[1:, 1:]) == 1).sum())


def building_crop(grid: Grid, size=150, max_corners=250):
    """The size x size window (stride 30) whose largest island is biggest among those with at
    most max_corners reflex corners; returns a Grid of that island alone."""
    h, w = grid.shape
    best = None
    for i in range(0, max(1, h - size), 30):
        for j in range(0, max(1, w - size), 30):
            win = grid.free[i : i + size, j : j + size]
            lab, n = ndimage.label(win)
            if n == 0:
                continue
            counts = np.bincount(lab.ravel())[1:]
            isl = lab == np.argmax(counts) + 1
            if counts.max() > (best[0] if best else 0) and reflex_corner_count(isl) <= max_corners:
                best = (counts.max(), i, j, isl)
    _, i, j, isl = best
    origin = grid.origin + np.array([j, i]) * grid.resolution
    return make_grid(isl, resolution=grid.resolution, origin=origin)


BUILDINGS = ["aws_small_house/map.yaml", "aws_bookstore/map.yaml", "intel_research_lab/intel.yaml"]


@pytest.mark.parametrize("scene", BUILDINGS)
def test_against_exact_shortest_paths_on_real_buildings(scene):
    path = SCENES / scene
    assert path.exists(), (
        f"{path} is missing: these tests need the real scenes in "
        "../shared/scenes beside the repository, or $SOS_BENCH_SCENES_DIR"
    )
    from sos_bench.grid import compute_grid
    from sos_bench.scenes import load_scene

    grid = building_crop(compute_grid(load_scene(str(path))))
    assert grid.free.sum() > 5000
    env = exact_environment(grid.free)
    rng = np.random.default_rng(11)
    rows, cols = np.nonzero(grid.free)
    to_cells = lambda xy: tuple((np.asarray(xy) - grid.origin) / grid.resolution)  # noqa: E731
    rel, lengths = [], []
    for _ in range(30):
        a, b = rng.integers(len(rows), size=2)
        s = grid.origin + (np.array([cols[a], rows[a]]) + rng.uniform(0.01, 0.99, 2)) * RES
        t = grid.origin + (np.array([cols[b], rows[b]]) + rng.uniform(0.01, 0.99, 2)) * RES
        r = shortest_path(grid, s, t)
        check_path(grid, r, s, t)
        _, exact = env.find_shortest_path(to_cells(s), to_cells(t))
        exact *= grid.resolution
        rel.append((r.length - exact) / max(exact, 1e-9))
        lengths.append((r.length, exact))
    rel, lengths = np.array(rel), np.array(lengths)
    assert np.median(rel) <= 0.01
    assert (lengths[:, 0] >= lengths[:, 1] - (0.05 + 0.005 * lengths[:, 1])).all()
    # stricter: our paths are feasible in the polygon, so never shorter than exact beyond the
    # 1e-4 cell the exact polygon was shrunk by
    assert (lengths[:, 0] >= lengths[:, 1] - 1e-4).all()
    assert rel.max() <= 0.02
    # Alg. 1 against the exact minimum over the goal set
    for _ in range(2):
        k = rng.integers(len(rows))
        goal = np.zeros_like(grid.free)
        goal[max(0, rows[k] - 2) : rows[k] + 3, max(0, cols[k] - 2) : cols[k] + 3] = True
        goal &= grid.free
        a = rng.integers(len(rows))
        s = grid.cell_centers(rows[a], cols[a])
        r = shortest_path_to_set(grid, s, goal)
        check_path(grid, r, s)
        exact = (
            min(
                env.find_shortest_path(to_cells(s), to_cells(grid.cell_centers(i, j)))[1]
                for i, j in zip(*np.nonzero(goal), strict=True)
            )
            * grid.resolution
        )
        assert exact - 1e-4 <= r.length <= exact * 1.01 + 1e-4
