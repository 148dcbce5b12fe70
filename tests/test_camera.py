"""Depth images at known pixels of analytic scenes."""

import math

import numpy as np
import pytest

from sos_bench.camera import DepthCamera, image_plane
from sos_bench.scenes.analytic import empty_room, table_and_shelf_room
from sos_bench.spec import Spec


@pytest.fixture(scope="module")
def room():
    return empty_room(4.0, 3.0)  # inner faces x=0, x=4, y=0, y=3; walls 2.5 m high


def test_centre_pixels_see_the_facing_wall(room):
    cam = DepthCamera(room, width=64, height=64)
    # facing +x from x=1: the wall at x=4 is 3 m ahead; centre pixels look 1/128 rad off axis
    depth = cam.render([[1.0, 1.5, 0.0], [2.0, 1.0, math.pi / 2], [3.0, 2.0, math.pi]])
    assert depth.shape == (3, 64, 64) and depth.dtype == np.float32
    np.testing.assert_allclose(depth[0, 31:33, 31:33], 3.0, atol=1e-5)
    np.testing.assert_allclose(depth[1, 31:33, 31:33], 2.0, atol=1e-5)  # +y wall at y=3
    np.testing.assert_allclose(depth[2, 31:33, 31:33], 3.0, atol=1e-5)  # -x wall at x=0


def test_z_depth_is_constant_across_a_facing_wall(room):
    cam = DepthCamera(room, width=32, height=32)
    depth = cam.render([[2.0, 1.5, 0.0]])[0]
    # rays to the x=4 wall at image x with |x| < 1.5/2 see the wall at z-depth 2 (not ray length)
    x, y, _ = image_plane(32, 32, 90.0)
    on_wall = (
        (np.abs(x)[None, :] * 2.0 < 1.5)
        & ((1.25 + y[:, None] * 2.0) < 2.5)
        & ((1.25 + y[:, None] * 2.0) > 0.0)
    )
    np.testing.assert_allclose(depth[on_wall], 2.0, atol=1e-5)


def test_row_zero_is_the_top_and_column_zero_the_left(room):
    cam = DepthCamera(room, width=16, height=16)
    depth = cam.render([[1.0, 2.0, 0.0]])[0]  # facing +x; the left wall (y=3) is 1 m away
    # top row: rays rise 15/16 per metre: over the 2.5 m wall 3 m ahead -> sky
    np.testing.assert_allclose(depth[0, 5:11], 10.0)
    # bottom row: the floor, 1.25 m below, reached at z-depth 1.25 / (15/16)
    np.testing.assert_allclose(depth[-1, 6:10], 1.25 / (15 / 16), atol=1e-5)
    # leftmost column, middle rows: the left wall (1 m) at z-depth 1 / (15/16)
    np.testing.assert_allclose(depth[7:9, 0], 1.0 / (15 / 16), atol=1e-5)
    # rightmost column: the right wall (y=0) is 2 m away
    np.testing.assert_allclose(depth[7:9, -1], 2.0 / (15 / 16), atol=1e-5)


def test_any_resolution_and_batch_equals_single(room):
    cam = DepthCamera(room, width=13, height=7)
    poses = np.array([[1.0, 1.0, 0.3], [3.0, 2.5, -2.0], [2.0, 1.5, 4.0]])
    batch = cam.render(poses)
    assert batch.shape == (3, 7, 13)
    for k in range(3):
        np.testing.assert_array_equal(batch[k], cam.render(poses[k : k + 1])[0])


def test_depth_is_clipped_to_max_depth():
    scene = table_and_shelf_room()
    cam = DepthCamera(scene, Spec(max_depth=1.0), width=8, height=8)
    depth = cam.render([[0.5, 2.0, 0.0]])[0]
    assert depth.max() == pytest.approx(1.0) and depth.min() >= 0


def test_table_is_seen_over_and_shelf_is_not():
    scene = table_and_shelf_room()
    cam = DepthCamera(scene, width=64, height=64)
    # facing +x from x=0.5, y=2: the table top (0.75 m) is below the camera's axis, so the
    # centre rows see past it to the shelf front at x=3.5 (3 m); the shelf (2 m) blocks the wall
    depth = cam.render([[0.5, 2.0, 0.0]])[0]
    np.testing.assert_allclose(depth[31:33, 31:33], 3.0, atol=1e-5)
    # from x=5.5 facing -x, the shelf back face at x=4.5 is 1 m ahead
    depth = cam.render([[5.5, 2.0, math.pi]])[0]
    np.testing.assert_allclose(depth[31:33, 31:33], 1.0, atol=1e-5)


def test_camera_height_follows_the_floor_height(room):
    cam = DepthCamera(room, Spec(camera_height=0.5), width=16, height=16)
    depth = cam.render([[2.0, 1.5, 0.0]])[0]
    np.testing.assert_allclose(depth[-1, 7:9], 0.5 / (15 / 16), atol=1e-5)
