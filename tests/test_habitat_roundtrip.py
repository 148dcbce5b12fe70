"""The Habitat round trip on ROS-map buildings: the y-up .glb that ``export`` writes for a map
rasterises to the map's own grid (same origin, shape and cells), so importing the export back
gives every episode of the committed real split its own ground truth again (docs/habitat.md,
"Round trip")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from sos_bench.episodes import read_episodes, write_episodes
from sos_bench.grid import compute_grid
from sos_bench.interop.habitat import export_habitat, import_habitat
from sos_bench.interop.habitat.glb import grid_safe_float32, write_y_up_glb
from sos_bench.scenes import load_scene

ROOT = Path(__file__).resolve().parents[1]
REAL_SPLIT = ROOT / "datasets" / "sos-real-v1" / "test.parquet"


def same_grid(a, b) -> None:
    assert a.shape == b.shape
    assert np.array_equal(a.origin, b.origin)
    assert a.resolution == b.resolution and a.floor_height == b.floor_height
    for name in ("free", "occupied", "floor"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


@pytest.fixture(scope="module")
def corner_map(tmp_path_factory):
    """A ROS map far from the world origin (float32 steps of 4-8 um) with walls on the grid's
    cell edges: convex, reflex and diagonal (checkerboard) corners, unknown cells, a border."""
    folder = tmp_path_factory.mktemp("corner-map")
    rng = np.random.default_rng(28)
    state = np.full((60, 80), 254, dtype=np.uint8)  # free
    state[:, :2] = state[:, -2:] = state[:2, :] = state[-2:, :] = 0  # occupied border
    state[20:35, 10:14] = 0  # a wall with convex corners
    state[20:24, 14:30] = 0  # ... and a reflex corner where they join
    state[40, 40] = state[41, 41] = 0  # two cells touching at one corner
    state[45:50, 60:66] = 205  # unknown (a wall, too)
    blobs = rng.random(state.shape) < 0.01  # scattered single cells
    state[blobs] = 0
    Image.fromarray(state).save(folder / "corners.pgm")
    (folder / "corners.yaml").write_text(
        "image: corners.pgm\nresolution: 0.05\norigin: [61.3, -47.85, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    scene = load_scene(str(folder / "corners.yaml"))
    return folder, scene, compute_grid(scene)


def test_a_maps_float32_copy_rasterises_to_its_own_grid(corner_map):
    folder, scene, grid = corner_map
    write_y_up_glb(scene, folder / "safe.glb", grid)
    same_grid(compute_grid(load_scene(str(folder / "safe.glb"))), grid)
    # every coordinate is one of its two float32 neighbours: nothing moves by a float32 step
    rounded = grid_safe_float32(scene, grid)
    assert np.array_equal(rounded, rounded.astype(np.float32).astype(np.float64))
    step = np.spacing(np.abs(scene.vertices).astype(np.float32)).astype(np.float64)
    assert np.all(np.abs(rounded - scene.vertices) < step)


def test_nearest_float32_rounding_would_change_the_grid(corner_map):
    """What the rounding is for: stored as plain float32, the same map gives another grid."""
    folder, scene, grid = corner_map
    write_y_up_glb(scene, folder / "nearest.glb")
    back = compute_grid(load_scene(str(folder / "nearest.glb")))
    differs = back.shape != grid.shape or not np.array_equal(back.occupied, grid.occupied)
    assert differs


def test_committed_real_split_round_trips_exactly_on_a_ros_map(tmp_path):
    """All 30 episodes of the ROS map nav2 depot in datasets/sos-real-v1: exported with the
    map's .glb, imported back from it: the same grid and the same ground truth, none dropped
    (with nearest float32 rounding 23 of its 30 geodesic distances and 9 inspection path
    lengths changed)."""
    episodes, meta = read_episodes(REAL_SPLIT)
    depot = [e for e in episodes if e.scene_id == "depot"]
    assert len(depot) == 30
    subset = tmp_path / "depot.parquet"
    write_episodes(subset, depot, meta)
    scenes_out = tmp_path / "scenes"
    report = export_habitat(subset, tmp_path / "habitat", scenes_out=scenes_out)
    assert set(report.written_scenes) == {"depot"}

    source = load_scene(str(ROOT / "scenes" / meta.scenes["depot"]["source"]))
    own, exported = compute_grid(source), compute_grid(load_scene(str(scenes_out / "depot.glb")))
    same_grid(exported, own)
    assert exported.free.sum() * exported.resolution**2 == own.free.sum() * own.resolution**2

    back = tmp_path / "back.parquet"
    imported = import_habitat(report.split_files["test"], scenes_out, back)
    assert imported.episodes_written == 30
    assert not any(imported.dropped.values())
    rows = {e.episode_id: e for e in read_episodes(back)[0]}
    assert sorted(rows) == sorted(e.episode_id for e in depot)
    for e in depot:  # the lengths on G too: measured exact here (docs/habitat.md: not always)
        r = rows[e.episode_id]
        for name in (
            "geodesic_distance",
            "inspection_path_length",
            "navigation_path_length",
            "navigation_visible_length",
            "euclidean_distance",
        ):
            assert getattr(r, name) == getattr(e, name), (e.episode_id, name)
        # |G|: a ray through a wall corner that moved by one float32 step can be decided the
        # other way (measured: 10 of these 30 episodes, at most 11 cells of 10,000-27,000)
        assert abs(r.visible_cell_count - e.visible_cell_count) <= 1e-3 * e.visible_cell_count


def test_a_procedural_apartments_copy_rasterises_to_its_own_grid(tmp_path):
    """procedural:3001 of the sos-procedural-v1 test split (boxes with shared corners and table
    tops on cell edges): nearest float32 rounding changed 68 of its free cells."""
    scene = load_scene("procedural:3001")
    grid = compute_grid(scene)
    write_y_up_glb(scene, tmp_path / "safe.glb", grid)
    same_grid(compute_grid(load_scene(str(tmp_path / "safe.glb"))), grid)
    write_y_up_glb(scene, tmp_path / "nearest.glb")
    assert not np.array_equal(
        compute_grid(load_scene(str(tmp_path / "nearest.glb"))).free, grid.free
    )
