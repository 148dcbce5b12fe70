"""Ground truth on analytic scenes with hand-computed answers, and Alg. 1's defining property."""

import math

import numpy as np
import pytest

from sos_bench.geodesics import distance_field, shortest_path
from sos_bench.grid import compute_grid
from sos_bench.groundtruth import ground_truth, navigation_goal, resample_polyline
from sos_bench.raycast import RayCaster
from sos_bench.scenes.analytic import empty_room, single_wall_room
from sos_bench.visibility import observable


def test_range_only_inspection_path_in_an_empty_room():
    # 12 x 4 m room, target 9 m away at camera height: G is the disc of radius 5 around T,
    # so the shortest inspection path is the straight line to its edge: 9 - 5 = 4 m
    scene = empty_room(12.0, 4.0)
    grid = compute_grid(scene)
    caster = RayCaster.from_scene(scene)
    S, T = np.array([1.025, 2.025]), np.array([10.025, 2.025, 1.25])
    gt = ground_truth(grid, caster, S, T)
    # the cell centre (5.025, 2.025) is exactly 5 m from T, on the line: 4 m, not about 4 m
    assert gt.inspection.length == pytest.approx(4.0, abs=1e-9)
    assert gt.inspection.goal_xy.tolist() == [5.025, 2.025]
    assert gt.navigation.length == pytest.approx(9.0, abs=1e-9)
    # along the straight navigation path T becomes visible at 4 m as well (a sample point)
    assert gt.navigation_visible_length == pytest.approx(4.0, abs=1e-9)


def test_inspection_goal_beyond_a_wall_end():
    # wall x in [2.95, 3.05], y in [0, 3] in a 6 x 4 room; S left of it near the top, T right of
    # it at camera height. T is visible from the points above the line L through T and the
    # wall's corner (3.05, 3.0). The foot of the perpendicular from S onto L lies outside the
    # room, so the nearest visible point is where L meets the top of the free space, y = 3.875
    # (cell centres more than 0.1 m from the blocked cells of the wall at y > 4).
    scene = single_wall_room(width=6.0, depth=4.0, wall_x=3.0, wall_to=3.0)
    grid = compute_grid(scene)
    caster = RayCaster.from_scene(scene)
    S, T = np.array([0.525, 3.525]), np.array([4.525, 1.025, 1.25])
    gt = ground_truth(grid, caster, S, T)
    slope = (3.0 - T[1]) / (3.05 - T[0])
    x_goal = 3.05 + (3.875 - 3.0) / slope
    expected = math.hypot(x_goal - S[0], 3.875 - S[1])
    assert gt.inspection.length == pytest.approx(expected, abs=0.05)
    assert gt.inspection.goal_xy[0] < 2.95 and gt.inspection.goal_xy[1] > 3.8
    assert len(gt.inspection.points) == 2  # a straight segment
    # the navigation path goes around the wall end to T: longer than the inspection path
    assert gt.navigation.length > gt.inspection.length + 1.0
    assert gt.navigation_visible_length >= gt.inspection.length - 0.05


def test_inspection_length_is_the_minimum_of_single_goal_geodesics():
    scene = single_wall_room(width=6.0, depth=4.0, wall_x=3.0, wall_to=3.0)
    grid = compute_grid(scene)
    caster = RayCaster.from_scene(scene)
    rng = np.random.default_rng(5)
    rows, cols = np.nonzero(grid.free)
    for _ in range(4):
        k, m = rng.integers(len(rows), size=2)
        S = grid.cell_centers(rows[k], cols[k])
        t_xy = grid.cell_centers(rows[m], cols[m])
        T = np.array([t_xy[0], t_xy[1], rng.uniform(0.5, 1.5)])
        gt = ground_truth(grid, caster, S, T)
        gi, gj = np.nonzero(gt.goal_set)
        if gt.goal_set[rows[k], cols[k]]:
            assert gt.inspection.length == pytest.approx(0.0, abs=0.04)
            continue
        # brute force: a shortest path to every goal cell (subsampled) and to the FMM minimum
        field = distance_field(grid, S)
        best = np.argsort(field[gi, gj])[:15]
        lengths = [shortest_path(grid, S, grid.cell_centers(gi[b], gj[b])).length for b in best]
        assert gt.inspection.length <= min(lengths) + 1e-6
        assert gt.inspection.length >= min(lengths) * 0.99 - 0.01
        assert gt.goal_set[gt.inspection.goal_cell]


def test_every_point_of_the_paths_is_navigable():
    scene = single_wall_room()
    grid = compute_grid(scene)
    gt = ground_truth(
        grid, RayCaster.from_scene(scene), np.array([1.525, 1.025]), np.array([4.525, 1.025, 0.8])
    )
    for path in (gt.inspection, gt.navigation):
        pts, _ = resample_polyline(path.points, 0.005)
        assert grid.is_free(pts).all()


def test_navigation_goal_is_the_nearest_navigable_cell_when_the_target_cell_is_blocked():
    grid = compute_grid(empty_room(4.0, 3.0))
    assert np.allclose(navigation_goal(grid, [2.0, 1.5]), [2.0, 1.5])
    g = navigation_goal(grid, [2.0, -0.05])  # inside the wall
    assert grid.is_free(g[None])[0] and g[1] == pytest.approx(0.125)


def test_navigation_visible_point_sees_the_target():
    scene = single_wall_room()
    grid = compute_grid(scene)
    caster = RayCaster.from_scene(scene)
    T = np.array([4.525, 1.025, 1.0])
    gt = ground_truth(grid, caster, np.array([1.525, 1.025]), T)
    pts, s = resample_polyline(gt.navigation.points, 0.01)
    k = int(np.argmin(np.abs(s - gt.navigation_visible_length)))
    p = pts[k]
    yaw = math.atan2(T[1] - p[1], T[0] - p[0])
    assert observable(caster, [[p[0], p[1], yaw]], T, 0.0)[0]
    if k > 0:
        q = pts[k - 1]
        yaw = math.atan2(T[1] - q[1], T[0] - q[0])
        assert not observable(caster, [[q[0], q[1], yaw]], T, 0.0)[0]
