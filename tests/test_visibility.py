"""The visibility rule and the candidate set G on analytic scenes, checked independently."""

import math

import numpy as np
import pytest

from sos_bench.camera import DepthCamera
from sos_bench.grid import compute_grid
from sos_bench.raycast import RayCaster
from sos_bench.scenes.analytic import empty_room, single_wall_room, table_and_shelf_room
from sos_bench.spec import Spec
from sos_bench.visibility import candidate_set, observable, observable_from_depth


def test_facing_and_field_of_view():
    scene = empty_room(6.0, 4.0)
    caster = RayCaster.from_scene(scene)
    target = [4.0, 2.0, 1.0]
    poses = [[1.0, 2.0, 0.0],                 # facing it
             [1.0, 2.0, math.pi],             # facing away
             [1.0, 2.0, math.radians(44)],    # target 44 deg right of the axis: inside 45
             [1.0, 2.0, math.radians(46)],    # 46 deg: outside the 90 deg FOV
             [4.0, 2.0, 0.0]]                 # d_target = 0: not observable
    assert observable(caster, poses, target, 0.0).tolist() == [True, False, True, False, False]


def test_vertical_field_of_view_and_range():
    scene = empty_room(12.0, 4.0)
    caster = RayCaster.from_scene(scene)
    low = [6.0, 2.0, 0.5]  # 0.75 m below the camera: needs >= 0.75 m floor distance (vfov 90)
    assert observable(caster, [[5.30, 2.0, 0.0]], low, 0.0).tolist() == [False]
    assert observable(caster, [[5.20, 2.0, 0.0]], low, 0.0).tolist() == [True]
    far = [11.0, 2.0, 1.25]
    assert observable(caster, [[6.05, 2.0, 0.0]], far, 0.0).tolist() == [True]   # 4.95 m
    assert observable(caster, [[5.95, 2.0, 0.0]], far, 0.0).tolist() == [False]  # 5.05 m > delta
    # a wide (non-square) reference image has a smaller vertical FOV
    wide = Spec(image_width=256, image_height=128)  # tan(vfov/2) = 0.5
    assert observable(caster, [[4.4, 2.0, 0.0]], low, 0.0, wide).tolist() == [True]   # 1.6 m
    assert observable(caster, [[4.6, 2.0, 0.0]], low, 0.0, wide).tolist() == [False]  # 1.4 m


def test_wall_occludes_and_tolerance_lets_a_target_touch_a_surface():
    scene = single_wall_room(width=6.0, depth=4.0, wall_x=3.0, wall_to=3.0)
    caster = RayCaster.from_scene(scene)
    behind = [4.0, 1.0, 1.0]
    assert observable(caster, [[2.0, 1.0, 0.0]], behind, 0.0).tolist() == [False]
    assert observable(caster, [[3.0, 3.6, -math.atan2(2.6, 1.0)]], behind, 0.0).tolist() == [True]
    # a target 1 cm in front of the x=6 wall is visible (tolerance 2 cm), one 3 cm behind is not
    assert observable(caster, [[4.0, 2.0, 0.0]], [5.99, 2.0, 1.25], 0.0).tolist() == [True]
    assert observable(caster, [[4.0, 2.0, 0.0]], [6.03, 2.0, 1.25], 0.0).tolist() == [False]


def test_seen_over_the_table_not_over_the_shelf():
    scene = table_and_shelf_room()
    caster = RayCaster.from_scene(scene)
    gap = [3.0, 2.0, 1.0]  # between the table (x 1.5-2.5, 0.75 m) and the shelf (x 3.5-4.5, 2 m)
    assert observable(caster, [[0.5, 2.0, 0.0]], gap, 0.0).tolist() == [True]
    assert observable(caster, [[5.5, 2.0, math.pi]], gap, 0.0).tolist() == [False]
    # a target low behind the table is hidden: the line of sight dips below 0.75 m over it
    low = [2.7, 2.0, 0.5]
    assert observable(caster, [[0.5, 2.0, 0.0]], low, 0.0).tolist() == [False]


def _segment_hits_rect(p, q, rect):
    """Independent 2D test: does segment p->q (arrays [N, 2], [2]) meet the closed rectangle?"""
    (x0, y0), (x1, y1) = rect
    t = np.linspace(0.0, 1.0, 4001)[None, :, None]
    pts = p[:, None, :] + (q[None, None, :] - p[:, None, :]) * t
    inside = (pts[..., 0] >= x0) & (pts[..., 0] <= x1) & (pts[..., 1] >= y0) & (pts[..., 1] <= y1)
    return inside.any(axis=1)


def test_candidate_set_matches_an_independent_2d_computation():
    spec = Spec()
    scene = single_wall_room(width=6.0, depth=4.0, wall_x=3.0, wall_to=3.0)
    grid = compute_grid(scene, spec)
    caster = RayCaster.from_scene(scene)
    target = np.array([4.5, 1.0, 1.0])
    G = candidate_set(grid, caster, target, spec)
    rows, cols = np.nonzero(grid.free)
    c = grid.cell_centers(rows, cols)
    d = np.hypot(*(target[:2] - c).T)
    # full-height walls: occlusion is the 2D segment meeting the inner wall's footprint
    blocked = _segment_hits_rect(c, target[:2], ((2.95, 0.0), (3.05, 3.0)))
    expected = (d > 0) & (d <= 5.0) & (np.abs(target[2] - 1.25) <= d) & ~blocked
    got = G[rows, cols]
    disagree = got != expected
    # disagreements can only come from rays grazing the wall's end (within the tolerance)
    assert disagree.sum() <= 3, np.c_[c[disagree], got[disagree]]
    assert got.sum() > 1000 and (~got).sum() > 1000


def test_candidate_set_equals_observable_facing_the_target():
    scene = table_and_shelf_room()
    grid = compute_grid(scene)
    caster = RayCaster.from_scene(scene)
    target = np.array([3.0, 2.0, 0.6])
    G = candidate_set(grid, caster, target)
    rows, cols = np.nonzero(grid.free)
    c = grid.cell_centers(rows, cols)
    yaw = np.arctan2(target[1] - c[:, 1], target[0] - c[:, 0])
    obs = observable(caster, np.column_stack([c, yaw]), target, 0.0)
    np.testing.assert_array_equal(G[rows, cols], obs)
    assert 0 < obs.sum() < len(obs)


def test_image_rule_agrees_with_the_geometric_rule_away_from_edges_and_differs_at_edges():
    scene = single_wall_room(width=6.0, depth=4.0, wall_x=3.0, wall_to=3.0)
    caster = RayCaster.from_scene(scene)
    cam = DepthCamera(scene, width=128, height=128, caster=caster)
    target = np.array([4.0, 3.2, 1.0])
    rng = np.random.default_rng(0)
    xy = np.column_stack([rng.uniform(0.2, 2.8, 300), rng.uniform(0.2, 3.8, 300)])
    yaw = np.arctan2(target[1] - xy[:, 1], target[0] - xy[:, 0]) + rng.uniform(-0.5, 0.5, 300)
    poses = np.column_stack([xy, yaw])
    geo = observable(caster, poses, target, 0.0)
    depths = cam.render(poses)
    img1 = np.array([observable_from_depth(d, cam, p, target) for d, p in zip(depths, poses)])
    img5 = np.array([observable_from_depth(d, cam, p, target, window=5)
                     for d, p in zip(depths, poses)])
    assert geo.sum() > 20 and (~geo).sum() > 20
    assert (img1 == geo).mean() > 0.97
    # where they differ, the line of sight passes close to the wall's end (3.0, 3.0)
    corner = np.array([3.0, 3.0])

    def miss_distance_to_corner(p):
        v = target[:2] - p[:2]
        s = np.clip(np.dot(corner - p[:2], v) / np.dot(v, v), 0, 1)
        return np.linalg.norm(p[:2] + s * v - corner)

    for p in poses[img1 != geo]:
        assert miss_distance_to_corner(p) < 0.1
    # averaging over 5 x 5 pixels changes the verdict only near the edge, and does somewhere
    assert (img5 != img1).any()
    for p in poses[img5 != img1]:
        assert miss_distance_to_corner(p) < 0.25
    # a grazing line of sight 1 cm past the wall's end: clear geometrically, while the pixel's
    # centre ray (1.5 cm wide at 1 m) meets the wall; and just behind the end, the 5 x 5 mean
    # of near wall and far background depths exceeds the target's depth: a false 'visible'
    def verdicts(y):
        pose = np.array([2.0, y, math.atan2(target[1] - y, target[0] - 2.0)])
        d = cam.render(pose[None])[0]
        return (bool(observable(caster, pose[None], target, 0.0)[0]),
                observable_from_depth(d, cam, pose, target),
                observable_from_depth(d, cam, pose, target, window=5))

    assert verdicts(2.825) == (True, False, True)
    assert verdicts(2.810) == (False, False, True)
    assert verdicts(2.900) == (True, True, True)
    assert verdicts(2.700) == (False, False, False)
