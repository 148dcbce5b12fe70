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
    poses = [
        [1.0, 2.0, 0.0],  # facing it
        [1.0, 2.0, math.pi],  # facing away
        [1.0, 2.0, math.radians(44)],  # target 44 deg right of the axis: inside 45
        [1.0, 2.0, math.radians(46)],  # 46 deg: outside the 90 deg FOV
        [4.0, 2.0, 0.0],
    ]  # d_target = 0: not observable
    assert observable(caster, poses, target, 0.0).tolist() == [True, False, True, False, False]


def test_vertical_field_of_view_and_range():
    scene = empty_room(12.0, 4.0)
    caster = RayCaster.from_scene(scene)
    low = [6.0, 2.0, 0.5]  # 0.75 m below the camera: needs >= 0.75 m floor distance (vfov 90)
    assert observable(caster, [[5.30, 2.0, 0.0]], low, 0.0).tolist() == [False]
    assert observable(caster, [[5.20, 2.0, 0.0]], low, 0.0).tolist() == [True]
    far = [11.0, 2.0, 1.25]
    assert observable(caster, [[6.05, 2.0, 0.0]], far, 0.0).tolist() == [True]  # 4.95 m
    assert observable(caster, [[5.95, 2.0, 0.0]], far, 0.0).tolist() == [False]  # 5.05 m > delta
    # a wide (non-square) reference image has a smaller vertical FOV
    wide = Spec(image_width=256, image_height=128)  # tan(vfov/2) = 0.5
    assert observable(caster, [[4.4, 2.0, 0.0]], low, 0.0, wide).tolist() == [True]  # 1.6 m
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
    img1 = np.array(
        [observable_from_depth(d, cam, p, target) for d, p in zip(depths, poses, strict=True)]
    )
    img5 = np.array(
        [
            observable_from_depth(d, cam, p, target, window=5)
            for d, p in zip(depths, poses, strict=True)
        ]
    )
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
        return (
            bool(observable(caster, pose[None], target, 0.0)[0]),
            observable_from_depth(d, cam, pose, target),
            observable_from_depth(d, cam, pose, target, window=5),
        )

    assert verdicts(2.825) == (True, False, True)
    assert verdicts(2.810) == (False, False, True)
    assert verdicts(2.900) == (True, True, True)
    assert verdicts(2.700) == (False, False, False)


# --------------------------------------------------------------------------------------------
# the rules of --visibility: geometric, depth, depth5x5

from sos_bench.camera import pixel_depths  # noqa: E402
from sos_bench.errors import ConditionError  # noqa: E402
from sos_bench.scenes.analytic import room_walls, scene_from_boxes  # noqa: E402
from sos_bench.visibility import (  # noqa: E402
    DEPTH,
    DEPTH_5X5,
    GEOMETRIC,
    VISIBILITY_RULES,
    centre_columns,
    visibility_rule,
)


def _room_with_boxes(*boxes):
    """The 6 x 4 m empty room (walls 2.5 m) with extra closed boxes (lo, hi)."""
    return scene_from_boxes(
        "boxes", (-0.1, -0.1), (6.1, 4.1), [*room_walls(0.0, 0.0, 6.0, 4.0), *boxes]
    )


def _yaw_putting_target_at_column(col: float, pose_xy, target) -> float:
    """The yaw from which T projects at continuous column ``col`` of the 128-px reference image."""
    bearing = math.atan2(target[1] - pose_xy[1], target[0] - pose_xy[0])
    return bearing + math.atan((col - 64.0) / 64.0)


def test_pixel_depths_are_the_rendered_pixels_bit_for_bit():
    scene = table_and_shelf_room()
    cam = DepthCamera(scene)
    rng = np.random.default_rng(3)
    poses = np.column_stack(
        [rng.uniform(0.3, 5.7, 40), rng.uniform(0.3, 3.7, 40), rng.uniform(-3, 3, 40)]
    )
    rows, cols = rng.integers(0, 128, (40, 9)), rng.integers(0, 128, (40, 9))
    got = pixel_depths(cam.caster, cam.eye_z, cam.spec, poses, rows, cols)
    want = cam.render(poses)[np.arange(40)[:, None], rows, cols]
    assert got.dtype == np.float32 and got.tobytes() == want.tobytes()


def test_thin_pole_hides_the_pixel_but_not_the_line_of_sight():
    # T at (5, 2, 1.2) seen from (1, 2) with T at column 64.9: the line of sight runs along
    # y = 2, pixel 64's centre ray (0.4 px to the left of T) crosses x = 3 at y = 2.0125, where
    # a 9 mm pole stands (y in [2.008, 2.017]): geometry sees T, the depth pixel reads the pole
    # (2 m < 4 m); in the 5 x 5 window only that column of 5 pixels hits the pole: the mean
    # (20 x ~5 m + 5 x 2 m) / 25 = 4.4 m exceeds T's 4 m.
    target = np.array([5.0, 2.0, 1.2])
    scene = _room_with_boxes(((2.995, 2.008, 0.0), (3.005, 2.017, 2.5)))
    caster = RayCaster.from_scene(scene)
    pose = np.array([[1.0, 2.0, _yaw_putting_target_at_column(64.9, (1.0, 2.0), target)]])
    verdicts = [
        bool(r.observable(caster, pose, target, 0.0)[0]) for r in (GEOMETRIC, DEPTH, DEPTH_5X5)
    ]
    assert verdicts == [True, False, True]
    # the same verdicts as the image form on a rendered image
    cam = DepthCamera(scene, caster=caster)
    image = cam.render(pose)[0]
    assert observable_from_depth(image, cam, pose[0], target) is False
    assert observable_from_depth(image, cam, pose[0], target, window=5) is True
    assert image[int(64 + 64 * 0.05 / 4), 64] == pytest.approx(2.0 - 0.005, abs=0.01)


def test_near_box_beside_the_target_fails_only_the_5x5_window():
    # T at the centre of pixel 64 (column 64.5): its pixel ray runs exactly to T. A box 1 m
    # ahead covers the ray directions of columns 65 and 66 (y in [1.96, 1.99] at x = 2, i.e.
    # 1.6 and 3.1 cm right of the line): geometry and the pixel see T (y = 2 is clear), the
    # 5 x 5 mean is (15 x ~5 m + 10 x ~1 m) / 25 = 3.4 m < 4 m.
    target = np.array([5.0, 2.0, 1.2])
    scene = _room_with_boxes(((1.99, 1.96, 0.0), (2.01, 1.99, 2.5)))
    caster = RayCaster.from_scene(scene)
    pose = np.array([[1.0, 2.0, _yaw_putting_target_at_column(64.5, (1.0, 2.0), target)]])
    verdicts = [
        bool(r.observable(caster, pose, target, 0.0)[0]) for r in (GEOMETRIC, DEPTH, DEPTH_5X5)
    ]
    assert verdicts == [True, True, False]
    cam = DepthCamera(scene, caster=caster)
    image = cam.render(pose)[0]
    r = int(64 + 64 * 0.05 / 4)
    window = image[r - 2 : r + 3, 62:67]
    assert np.count_nonzero(window < 1.5) == 10  # columns 65 and 66 see the box
    assert window.mean() < 4.0 - 0.02


def test_depth_rules_candidate_set_is_the_rule_at_the_facing_yaw_in_both_centre_columns():
    # independent of observable_in_depth's own column handling: render the image turned a hair
    # left and right of facing T (T in pixel 64, then 63) and apply the image form to each
    scene = single_wall_room(width=6.0, depth=4.0, wall_x=3.0, wall_to=3.0)
    spec = Spec()
    grid = compute_grid(scene, spec)
    caster = RayCaster.from_scene(scene)
    cam = DepthCamera(scene, spec, caster=caster)
    target = np.array([4.0, 3.2, 1.0])
    assert centre_columns(128).tolist() == [63, 64] and centre_columns(127).tolist() == [63]
    rows, cols = np.nonzero(grid.free)
    centres = grid.cell_centers(rows, cols)
    # the cells whose sight line to T passes within 2 cm of a corner of the wall's end (x 2.95
    # and 3.05, y 3), where the two centre columns can part (about 40 % of these cells)
    along = centres - target[:2]

    def passes_within(corner, distance):
        t = np.clip(((corner - target[:2]) @ along.T) / (along**2).sum(axis=1), 0, 1)
        return np.hypot(*(target[:2] + t[:, None] * along - corner).T) < distance

    near_edge = passes_within(np.array([2.95, 3.0]), 0.02)
    near_edge |= passes_within(np.array([3.05, 3.0]), 0.02)
    assert 60 < near_edge.sum() < 0.1 * len(centres)
    rng = np.random.default_rng(1)
    pick = rng.choice(np.flatnonzero(near_edge), 60, replace=False)
    for rule in (DEPTH, DEPTH_5X5):
        G = candidate_set(grid, caster, target, spec, rule)
        parted = 0
        for k in pick:
            xy = centres[k]
            yaw = math.atan2(target[1] - xy[1], target[0] - xy[0])
            both = []
            for eps in (1e-9, -1e-9):
                pose = np.array([xy[0], xy[1], yaw + eps])
                both.append(
                    observable_from_depth(
                        cam.render(pose[None])[0], cam, pose, target, window=rule.window
                    )
                )
            assert G[rows[k], cols[k]] == all(both), (rule.name, xy)
            parted += both[0] != both[1]
        assert parted >= 5, rule.name  # cells where "both columns" is not "either column"
    # the geometric rule's set is the one of the episode files
    np.testing.assert_array_equal(
        candidate_set(grid, caster, target, spec, GEOMETRIC),
        candidate_set(grid, caster, target, spec),
    )
    G1 = candidate_set(grid, caster, target, spec, DEPTH)
    G5 = candidate_set(grid, caster, target, spec, DEPTH_5X5)
    G0 = candidate_set(grid, caster, target, spec)
    assert G1.sum() > 100 and (G1 != G0).sum() < 0.05 * G0.sum() and (G5 != G1).any()


def test_visibility_rules_by_name():
    assert list(VISIBILITY_RULES) == ["geometric", "depth", "depth5x5"]
    assert visibility_rule(None) is GEOMETRIC and visibility_rule("depth5x5").window == 5
    with pytest.raises(
        ConditionError, match=r"unknown visibility rule 'depth5'; use one of .*depth5x5"
    ):
        visibility_rule("depth5")
