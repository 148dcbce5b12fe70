"""SceneContext: the one chain scene -> grid (cached or not) -> ray caster -> cameras."""

import pickle

import numpy as np
import pytest

from sos_bench import grid as grid_mod
from sos_bench.cache import CacheSettings
from sos_bench.context import SceneContext, scene_grid
from sos_bench.errors import NoFreeSpaceError
from sos_bench.grid import label_islands
from sos_bench.scenes import load_scene
from sos_bench.scenes.analytic import empty_room
from sos_bench.spec import DEFAULT_SPEC

ARRAYS = ("free", "occupied", "floor", "islands", "blocked_padded")


def assert_same_grid(a, b):
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y), name
    assert (a.resolution, a.floor_height) == (b.resolution, b.floor_height)
    assert np.array_equal(a.origin, b.origin)
    for x, y in zip(a.reflex_corners, b.reflex_corners, strict=True):
        assert np.array_equal(x, y)


def test_cached_and_uncached_contexts_hold_the_same_grid(tmp_path, monkeypatch):
    computed = []
    real = grid_mod.compute_grid

    def counting(*args, **kwargs):
        computed.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(grid_mod, "compute_grid", counting)
    settings = CacheSettings(enabled=True, root=str(tmp_path / "cache"))
    uncached = SceneContext.load("procedural:3", DEFAULT_SPEC)
    first = SceneContext.load("procedural:3", DEFAULT_SPEC, cache=settings)  # computed, stored
    n_computed = len(computed)
    second = SceneContext.load("procedural:3", DEFAULT_SPEC, cache=settings)  # read back
    assert len(computed) == n_computed, "the second load must come from the cache"
    assert list((tmp_path / "cache").rglob("*.npz"))
    assert_same_grid(uncached.grid, first.grid)
    assert_same_grid(uncached.grid, second.grid)
    assert second.scene.sha256 == uncached.scene.sha256


def test_from_scene_is_load_and_cameras_share_the_caster():
    scene = load_scene("procedural:3")
    context = SceneContext.from_scene(scene)
    assert_same_grid(context.grid, SceneContext.load("procedural:3").grid)
    cam = context.camera(32, 48)
    assert context.camera(32, 48) is cam and (cam.height, cam.width) == (32, 48)
    assert cam.caster is context.caster and context.camera(16, 16).caster is context.caster


def test_a_scene_without_navigable_space_is_refused():
    with pytest.raises(NoFreeSpaceError, match="no navigable cell"):
        scene_grid(empty_room(0.2, 0.2))
    with pytest.raises(NoFreeSpaceError):
        SceneContext.from_scene(empty_room(0.2, 0.2))


def test_grid_is_frozen_and_its_derived_arrays_are_current():
    grid = SceneContext.from_scene(empty_room()).grid
    for name in ("free", "occupied", "floor", "origin", "islands", "blocked_padded"):
        with pytest.raises(ValueError):
            getattr(grid, name)[0] = 1  # read-only: no cached array can go stale
    with pytest.raises(AttributeError):
        grid.resolution = 1.0
    assert grid.islands is grid.islands  # computed once
    assert np.array_equal(grid.islands, label_islands(grid.free))
    assert np.array_equal(grid.blocked_padded[1:-1, 1:-1], ~grid.free)
    assert grid.blocked_padded[0].all() and grid.blocked_padded[:, -1].all()
    copy = pickle.loads(pickle.dumps(grid))
    assert_same_grid(copy, grid)
    assert not copy.free.flags.writeable
