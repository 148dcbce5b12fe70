"""Procedural apartments (sos_bench/scenes/procedural.py): determinism, plan rules, mesh sanity."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy import ndimage

from sos_bench.scenes import load_scene
from sos_bench.scenes.procedural import (
    CEILING_HEIGHT,
    FURNITURE_TYPES,
    GENERATOR_VERSION,
    WALL_HEIGHT,
    procedural_layout,
    procedural_scene,
)

SEEDS = list(range(30))
CAMERA_HEIGHT = 1.25
TOL = 1e-6


@pytest.fixture(scope="module")
def layouts():
    return {seed: procedural_layout(seed) for seed in SEEDS}


def _boxes(scene, layout):
    """Vertices [K, 8, 3] and faces [K, 12, 3] (local 0..7) of the wall and furniture boxes."""
    count = len(layout.walls) + len(layout.furniture)
    assert scene.vertices.shape[0] == 8 + 8 * count
    assert scene.faces.shape[0] == 4 + 12 * count
    vertices = scene.vertices[8:].reshape(count, 8, 3)
    faces = scene.faces[4:].reshape(count, 12, 3) - 8 - 8 * np.arange(count)[:, None, None]
    return vertices, faces


def _clearance_zone(opening):
    """The doorway grown by 1 m on both sides, across its wall (the thin side of the opening)."""
    if opening.x_size > opening.y_size:
        return opening.grown(0.0, 1.0)
    return opening.grown(1.0, 0.0)


def _root(parent, k):
    while parent[k] != k:
        k = parent[k]
    return k


# --- determinism and the Scene record -------------------------------------------------------


def test_same_seed_gives_identical_mesh_bytes():
    a, b = procedural_scene(7), procedural_scene(7)
    assert a.vertices.dtype == np.float64 and a.faces.dtype == np.int32
    assert a.vertices.tobytes() == b.vertices.tobytes()
    assert a.faces.tobytes() == b.faces.tobytes()
    assert a.mesh_sha256() == b.mesh_sha256() == a.sha256


def test_different_seeds_give_different_scenes():
    digests = {procedural_scene(seed).sha256 for seed in range(10)}
    assert len(digests) == 10
    sizes = {procedural_layout(seed).size for seed in range(10)}
    assert len(sizes) == 10


def test_scene_record_fields():
    scene = procedural_scene(3)
    assert GENERATOR_VERSION == "1"
    assert scene.scene_id == "procedural-3"
    assert scene.source == "procedural:3"
    assert scene.kind == "procedural"
    assert scene.floor_height == 0.0
    assert scene.source_files == ()
    assert load_scene("procedural:3").sha256 == scene.sha256


def test_coordinates_are_whole_millimetres():
    v = procedural_scene(11).vertices
    assert np.array_equal(np.round(v, 3), v)


def test_layout_is_deterministic():
    assert procedural_layout(5) == procedural_layout(5)
    assert procedural_layout(5) != procedural_layout(6)


# --- the plan -------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_footprint_rooms_doors(seed, layouts):
    layout = layouts[seed]
    size_x, size_y = layout.size
    assert 8.0 <= size_x <= 25.0 and 8.0 <= size_y <= 25.0
    for room in layout.rooms:
        assert 2.5 - TOL <= room.x_size <= 6.0 + TOL
        assert 2.5 - TOL <= room.y_size <= 6.0 + TOL
    if layout.corridor is not None:
        assert 1.2 - TOL <= min(layout.corridor.x_size, layout.corridor.y_size) <= 1.8 + TOL
    spaces = layout.spaces
    for i, a in enumerate(spaces):
        for b in spaces[i + 1 :]:
            assert not a.overlaps(b)
        for wall in layout.walls:
            assert not a.overlaps(wall)
    for door in layout.doors:
        assert 0.8 - TOL <= door.width <= 1.2 + TOL
        (x0, y0), (x1, y1) = door.segment
        assert np.hypot(x1 - x0, y1 - y0) == pytest.approx(door.width)
        assert not any(door.opening.overlaps(wall) for wall in layout.walls)
        # The doorway joins its two spaces: growing it across the wall reaches both.
        reach = door.clearance
        assert reach.overlaps(spaces[door.a]) and reach.overlaps(spaces[door.b])


@pytest.mark.parametrize("seed", SEEDS)
def test_door_graph_is_connected_with_loops(seed, layouts):
    layout = layouts[seed]
    n = len(layout.spaces)
    parent = list(range(n))
    for door in layout.doors:
        parent[_root(parent, door.a)] = _root(parent, door.b)
    assert len({_root(parent, k) for k in range(n)}) == 1
    assert len(layout.doors) >= n  # a spanning tree has n - 1 doors; at least one closes a loop


@pytest.mark.parametrize("seed", SEEDS)
def test_furniture_rules(seed, layouts):
    layout = layouts[seed]
    zones = [_clearance_zone(door.opening) for door in layout.doors]
    for k, piece in enumerate(layout.furniture):
        fp = piece.footprint
        room = layout.rooms[piece.room]
        assert room.x0 - TOL <= fp.x0 < fp.x1 <= room.x1 + TOL
        assert room.y0 - TOL <= fp.y0 < fp.y1 <= room.y1 + TOL
        gaps = [fp.x0 - room.x0, room.x1 - fp.x1, fp.y0 - room.y0, room.y1 - fp.y1]
        assert min(gaps) < TOL, "every piece stands against a wall"
        assert all(g < TOL or g >= 0.5 - TOL for g in gaps)
        assert not any(fp.overlaps(zone) for zone in zones)
        lo, hi = FURNITURE_TYPES[piece.kind][2]
        assert lo - TOL <= piece.height <= hi + TOL
        assert 0.4 - TOL <= piece.height <= 0.9 + TOL or 1.8 - TOL <= piece.height <= 2.2 + TOL
        for other in layout.furniture[k + 1 :]:
            if other.room == piece.room:  # pieces in different rooms have a wall between them
                assert fp.distance(other.footprint) >= 0.5 - TOL


def test_furniture_mix_across_seeds(layouts):
    mixed = 0
    for layout in layouts.values():
        heights = [piece.height for piece in layout.furniture]
        mixed += min(heights) < CAMERA_HEIGHT < max(heights)
        assert 1.5 <= len(layout.furniture) / len(layout.rooms) <= 5.0
    assert mixed >= 0.9 * len(layouts)
    kinds = {piece.kind for layout in layouts.values() for piece in layout.furniture}
    assert kinds == set(FURNITURE_TYPES)
    assert any(layout.corridor is not None for layout in layouts.values())


def _free_space(layout, resolution=0.05, agent_radius=0.1):
    """Navigable cells of the plan: not in a wall or furniture, eroded by the agent radius."""
    nx = int(np.ceil(layout.size[0] / resolution))
    ny = int(np.ceil(layout.size[1] / resolution))
    xs = (np.arange(nx) + 0.5) * resolution
    ys = (np.arange(ny) + 0.5) * resolution
    occupied = np.zeros((ny, nx), dtype=bool)
    for r in list(layout.walls) + [piece.footprint for piece in layout.furniture]:
        occupied[np.ix_((ys >= r.y0) & (ys < r.y1), (xs >= r.x0) & (xs < r.x1))] = True
    grow = round(agent_radius / resolution)
    return ~ndimage.binary_dilation(occupied, iterations=grow), resolution


@pytest.mark.parametrize("seed", SEEDS[:10])
def test_free_space_is_one_island(seed, layouts):
    layout = layouts[seed]
    free, res = _free_space(layout)
    _, count = ndimage.label(free)
    assert count == 1
    for space in layout.spaces:
        cx, cy = space.center
        assert free[int(cy / res), int(cx / res)]


def test_walls_make_detours():
    """Some 3.5-4.5 m pairs must have walking / straight-line distance in [1.1, 1.5]."""
    import skfmm  # a runtime dependency: a missing one fails here

    rng = np.random.default_rng(0)
    ratios = []
    for seed in range(3):
        free, res = _free_space(procedural_layout(seed))
        cells = np.argwhere(free)
        rows, cols = np.indices(free.shape)
        for _ in range(4):
            r, c = cells[rng.integers(len(cells))]
            phi = np.ones(free.shape)
            phi[r, c] = -1.0
            walk = skfmm.distance(np.ma.MaskedArray(phi, ~free), dx=res)
            straight = np.hypot(rows - r, cols - c) * res
            ring = (straight > 3.5) & (straight < 4.5) & free & ~np.ma.getmaskarray(walk)
            ratios.extend((walk.data[ring] + 0.5 * res) / straight[ring])
    ratios = np.asarray(ratios)
    assert ratios.size > 0
    assert np.mean((ratios >= 1.1) & (ratios <= 1.5)) > 0.05
    assert np.mean(ratios < 1.1) > 0.05  # and many are nearly straight


# --- the mesh -------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_mesh_sanity(seed, layouts):
    layout = layouts[seed]
    scene = procedural_scene(seed)
    tri = scene.triangles
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(np.linalg.norm(cross, axis=1) > 1e-9), "degenerate face"
    lo, hi = scene.bounds
    assert np.allclose(lo, 0.0)
    assert np.allclose(hi, [layout.size[0], layout.size[1], CEILING_HEIGHT])
    # Floor: faces 0-1, at z = 0, facing up, covering the footprint; ceiling: faces 2-3, down.
    area = layout.size[0] * layout.size[1]
    for faces, z, sign in ((slice(0, 2), 0.0, 1.0), (slice(2, 4), CEILING_HEIGHT, -1.0)):
        assert np.allclose(tri[faces][..., 2], z)
        assert np.all(np.sign(cross[faces, 2]) == sign)
        assert 0.5 * np.abs(cross[faces, 2]).sum() == pytest.approx(area)

    vertices, faces = _boxes(scene, layout)
    footprints = list(layout.walls) + [piece.footprint for piece in layout.furniture]
    heights = [WALL_HEIGHT] * len(layout.walls) + [piece.height for piece in layout.furniture]
    assert np.all(faces[0] == faces), "every box uses the same 12 triangles"
    for v, fp, height in zip(vertices, footprints, heights, strict=True):
        assert np.allclose(v.min(axis=0), [fp.x0, fp.y0, 0.0])
        assert np.allclose(v.max(axis=0), [fp.x1, fp.y1, height])
    box = trimesh.Trimesh(vertices[0], faces[0], process=False)
    assert box.is_watertight and box.is_winding_consistent
    for v, fp, height in zip(vertices, footprints, heights, strict=True):
        box = trimesh.Trimesh(v, faces[0], process=False)
        assert box.volume == pytest.approx(fp.x_size * fp.y_size * height, rel=1e-6)


def test_box_edges_are_shared_by_two_faces():
    layout = procedural_layout(0)
    vertices, faces = _boxes(procedural_scene(0), layout)
    local = faces[0]
    edges = np.sort(np.concatenate([local[:, [0, 1]], local[:, [1, 2]], local[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)
    # Each directed edge appears once: consistent winding.
    directed = np.concatenate([local[:, [0, 1]], local[:, [1, 2]], local[:, [2, 0]]])
    assert len(np.unique(directed, axis=0)) == len(directed)
    walls = vertices[: len(layout.walls)]
    assert np.allclose(walls[..., 2].max(axis=1), WALL_HEIGHT)
