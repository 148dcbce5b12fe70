"""Occupancy, floor, erosion and islands on analytic scenes with hand-computed answers."""

import numpy as np
import pytest

from sos_bench.grid import compute_grid, label_islands
from sos_bench.scenes.analytic import (
    empty_room,
    room_walls,
    scene_from_boxes,
    single_wall_room,
    table_and_shelf_room,
)
from sos_bench.spec import Spec


def cells_with_centres_in(grid, x0, x1, y0, y1):
    h, w = grid.shape
    rows, cols = np.mgrid[0:h, 0:w]
    c = grid.cell_centers(rows, cols)
    return (c[..., 0] > x0) & (c[..., 0] < x1) & (c[..., 1] > y0) & (c[..., 1] < y1)


def test_empty_room_free_space_is_the_inner_rectangle_less_the_radius():
    grid = compute_grid(empty_room(4.0, 3.0))
    # blocked cells end at the wall's inner face (x=0); with radius 0.1 = 2 cells, cells whose
    # centre is 0.025 or 0.075 m from the wall are within the radius of a blocked cell centre
    # (distance 0.05 / 0.1, not > 0.1), the first free centre is at 0.125 m.
    expected = cells_with_centres_in(grid, 0.1, 3.9, 0.1, 2.9)
    np.testing.assert_array_equal(grid.free, expected)
    assert grid.free.sum() == 76 * 56
    assert grid.island_count == 1


def test_empty_room_occupied_cells_are_exactly_the_walls():
    grid = compute_grid(empty_room(4.0, 3.0))
    outer = cells_with_centres_in(grid, -0.1, 4.1, -0.1, 3.1)
    inner = cells_with_centres_in(grid, 0.0, 4.0, 0.0, 3.0)
    np.testing.assert_array_equal(grid.occupied, outer & ~inner)


def test_erosion_radius_zero_and_larger_radius():
    scene = empty_room(4.0, 3.0)
    g0 = compute_grid(scene, Spec(agent_radius=0.0))
    np.testing.assert_array_equal(g0.free, cells_with_centres_in(g0, 0.0, 4.0, 0.0, 3.0))
    g3 = compute_grid(scene, Spec(agent_radius=0.3))
    # centres must be > 0.3 from the centre -0.025 of the wall cell: first free centre 0.325
    np.testing.assert_array_equal(g3.free, cells_with_centres_in(g3, 0.3, 3.7, 0.3, 2.7))


def test_single_wall_blocks_two_cell_columns():
    grid = compute_grid(single_wall_room(width=6.0, depth=4.0, wall_x=3.0, wall_to=3.0))
    wall = cells_with_centres_in(grid, 2.95, 3.05, 0.0, 3.0)
    assert grid.occupied[wall].all()
    beside = cells_with_centres_in(grid, 2.9, 2.95, 0.0, 3.0) | cells_with_centres_in(
        grid, 3.05, 3.1, 0.0, 3.0
    )
    assert not grid.occupied[beside].any()
    assert not grid.occupied[cells_with_centres_in(grid, 2.9, 3.1, 3.0, 4.0)].any()
    assert grid.island_count == 1


def test_table_and_shelf_are_obstacles_including_their_interiors():
    grid = compute_grid(table_and_shelf_room())
    table = cells_with_centres_in(grid, 1.5, 2.5, 1.5, 2.5)
    shelf = cells_with_centres_in(grid, 3.5, 4.5, 1.5, 2.5)
    assert grid.occupied[table].all() and table.sum() == 400
    assert grid.occupied[shelf].all() and shelf.sum() == 400
    assert not grid.free[table | shelf].any()


def test_geometry_below_climb_or_above_agent_height_does_not_block():
    boxes = [
        *room_walls(0, 0, 4, 3),
        ((0.5, 0.5, 0.0), (1.5, 1.5, 0.15)),  # a 15 cm mat: climbable
        ((2.0, 0.5, 1.6), (3.0, 1.5, 2.0)),  # a shelf hanging above the robot
        ((2.0, 2.0, 1.0), (3.0, 2.5, 1.2)),  # a shelf hanging at body height: blocks
    ]
    grid = compute_grid(scene_from_boxes("mixed", (-0.1, -0.1), (4.1, 3.1), boxes))
    mat = cells_with_centres_in(grid, 0.5, 1.5, 0.5, 1.5)
    high = cells_with_centres_in(grid, 2.0, 3.0, 0.5, 1.5)
    body = cells_with_centres_in(grid, 2.0, 3.0, 2.0, 2.5)
    assert not grid.occupied[mat].any()
    assert not grid.occupied[high].any()
    assert grid.occupied[body].all()


def test_cells_without_floor_are_not_navigable():
    # two floor quads with a 1 m gap between x=2 and x=3
    from sos_bench.scenes.analytic import box_mesh, combine, floor_quad
    from sos_bench.scenes.scene import Scene, mesh_digest

    parts = [floor_quad((0, 0), (2, 3)), floor_quad((3, 0), (5, 3))]
    parts += [box_mesh(lo, hi) for lo, hi in room_walls(0, 0, 5, 3)]
    v, f = combine(parts)
    grid = compute_grid(Scene(v, f, 0.0, "gap", "analytic:gap", mesh_digest(v, f), "analytic"))
    gap = cells_with_centres_in(grid, 2.0, 3.0, 0.0, 3.0)
    assert not grid.floor[gap].any()
    assert not grid.free[cells_with_centres_in(grid, 1.9, 3.1, 0.0, 3.0)].any()
    assert grid.island_count == 2
    areas = grid.island_areas()
    assert areas[0] >= areas[1]


def test_island_labels_are_ordered_by_area():
    free = np.zeros((10, 20), bool)
    free[1:3, 1:3] = True  # 4 cells, first in row-major order
    free[5:9, 5:15] = True  # 40 cells
    free[1:3, 10:13] = True  # 6 cells
    labels = label_islands(free)
    assert labels[6, 6] == 1 and labels[1, 10] == 2 and labels[1, 1] == 3
    assert (labels[~free] == 0).all()
    # diagonal contact does not connect (4-connectivity)
    diag = np.zeros((4, 4), bool)
    diag[0, 0] = diag[1, 1] = True
    assert label_islands(diag).max() == 2


def test_grid_npz_has_exactly_the_documented_arrays(tmp_path):
    grid = compute_grid(empty_room())
    path = tmp_path / "g.npz"
    grid.save_npz(path)
    with np.load(path) as data:
        assert sorted(data.files) == ["free", "occupied", "origin", "resolution"]
        assert data["free"].dtype == bool and data["occupied"].dtype == bool
        assert data["free"].shape == grid.shape
        assert float(data["resolution"]) == pytest.approx(0.05)
        np.testing.assert_allclose(data["origin"], grid.origin)
        # the documented cell-centre formula locates a known free point
        i, j = np.argwhere(data["free"])[0]
        x = data["origin"][0] + (j + 0.5) * data["resolution"]
        y = data["origin"][1] + (i + 0.5) * data["resolution"]
        assert 0.1 < x < 3.9 and 0.1 < y < 2.9


def test_world_to_cell_round_trip():
    grid = compute_grid(empty_room())
    rows, cols = np.array([5, 20, 40]), np.array([7, 30, 60])
    r, c = grid.world_to_cell(grid.cell_centers(rows, cols))
    np.testing.assert_array_equal(r, rows)
    np.testing.assert_array_equal(c, cols)
    assert not grid.is_free(np.array([[-50.0, -50.0]]))[0]
