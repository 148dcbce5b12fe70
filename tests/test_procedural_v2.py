"""Procedural buildings v2 (procedural-v2:SEED): determinism, navigability, traits."""

import math

import numpy as np
import pytest

from sos_bench.errors import SceneError
from sos_bench.grid import compute_grid
from sos_bench.scenes import load_scene
from sos_bench.scenes.ceilings import ceiling_cover
from sos_bench.scenes.procedural_v2 import (
    FAMILIES,
    TRAITS,
    build_procedural_v2_plan,
    plan_mesh,
    procedural_v2_family,
    procedural_v2_plan,
    procedural_v2_scene,
)
from sos_bench.scenes.scene import mesh_digest
from sos_bench.spec import DEFAULT_SPEC

# two seeds of each family (see test_families_of_the_seeds_below)
SEEDS = {"slam": (0, 2), "hall": (1, 12), "office": (3, 5), "apartment": (9, 18)}
ALL_SEEDS = sorted(s for pair in SEEDS.values() for s in pair)


@pytest.fixture(scope="module")
def built():
    """seed -> (plan, scene, grid)."""
    out = {}
    for seed in ALL_SEEDS:
        scene = procedural_v2_scene(seed)
        out[seed] = (procedural_v2_plan(seed), scene, compute_grid(scene))
    return out


def test_families_of_the_seeds_below():
    for family, seeds in SEEDS.items():
        for seed in seeds:
            assert procedural_v2_family(seed) == family


def test_same_seed_same_bytes_and_no_global_rng():
    # built afresh: procedural_v2_plan is cached, so it would hand the same plan twice
    state = np.random.get_state()[1].copy()
    a = plan_mesh(build_procedural_v2_plan(7))
    b = plan_mesh(build_procedural_v2_plan(7))
    assert (np.random.get_state()[1] == state).all()
    assert mesh_digest(*a) == mesh_digest(*b)
    digests = {mesh_digest(*plan_mesh(procedural_v2_plan(s))) for s in range(6)}
    assert len(digests) == 6
    scene = load_scene("procedural-v2:7")
    assert scene.sha256 == mesh_digest(*a) == scene.mesh_sha256()
    assert scene.scene_id == "procedural-v2-7" and scene.source == "procedural-v2:7"
    assert scene.kind == "procedural" and scene.ceiling is None
    # v1 is another family: the same seed is another scene
    assert load_scene("procedural:7").sha256 != scene.sha256


@pytest.mark.parametrize(
    "arg, message",
    [
        ("procedural-v2:x", "not an integer"),
        ("procedural-v2:-3", ">= 0"),
        ("procedural-v3:1", "procedural-v2:"),
    ],
)
def test_bad_arguments(arg, message):
    with pytest.raises(SceneError, match=message):
        load_scene(arg)


def test_v2_has_its_own_ceiling_and_auto_leaves_it(built):
    for seed, (plan, scene, _) in built.items():
        tri = scene.triangles
        normal_z = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]
        top = np.isclose(tri[..., 2], plan.ceiling_height).all(axis=1) & (normal_z < 0)
        assert 0.5 * np.abs(normal_z[top]).sum() >= 0.99 * plan.size[0] * plan.size[1], seed
        assert ceiling_cover(scene, DEFAULT_SPEC)[0] == 1.0
        assert scene.vertices[:, 2].max() == pytest.approx(plan.ceiling_height)


def _plan_xy(plan, world_xy):
    c, s = math.cos(plan.turn), math.sin(plan.turn)
    return np.asarray(world_xy) @ np.array([[c, -s], [s, c]])


def test_navigable_one_main_island(built):
    for seed, (_plan, _, grid) in built.items():
        free = grid.free.sum() * grid.resolution**2
        assert free > 40.0, seed
        areas = np.bincount(grid.islands[grid.islands > 0])
        # islands: 1 holds the building; the rest are pockets between pieces, under 1 m^2 each
        assert areas[1] >= 0.98 * grid.free.sum(), seed
        assert (areas[2:] * grid.resolution**2 < 1.0).all(), seed


def test_doors_are_passable(built):
    assert sum(len(plan.openings) for plan, _, _ in built.values()) > 2 * len(built)
    for seed, (plan, _, grid) in built.items():
        for o in plan.openings:
            assert o.width >= 0.8
            x, y = plan.to_world(np.array(o.center))
            j = int(np.floor((x - grid.origin[0]) / grid.resolution))
            i = int(np.floor((y - grid.origin[1]) / grid.resolution))
            assert (grid.islands[i - 1 : i + 2, j - 1 : j + 2] == 1).any(), (seed, o)


def test_furniture_never_seals_a_room(built):
    for seed, (plan, _, grid) in built.items():
        rows, cols = np.nonzero(grid.free)
        centres = grid.origin + (np.column_stack([cols, rows]) + 0.5) * grid.resolution
        local = _plan_xy(plan, centres)
        island = grid.islands[rows, cols]
        for kind, room in plan.spaces:
            inside = (
                (local[:, 0] > room.x0)
                & (local[:, 0] < room.x1)
                & (local[:, 1] > room.y0)
                & (local[:, 1] < room.y1)
            )
            assert inside.sum() * grid.resolution**2 > 1.0, (seed, kind, room)
            assert (island[inside] == 1).mean() >= 0.95, (seed, kind, room)


TRAIT_SEEDS = sorted(set(range(10)) | set(ALL_SEEDS))
"""The first ten seeds (every family and every trait among them) and the two of each family
above (12 and 18 beyond ten; their plans cached by ``built``): 12 plans of 0.5 s each, where
seeds 0-39 took 22 s."""


def test_traits_present_across_seeds():
    plans = [procedural_v2_plan(s) for s in TRAIT_SEEDS]
    assert {p.family for p in plans} == set(FAMILIES)
    seen = {t for p in plans for t in p.traits}
    assert seen == set(TRAITS)
    # the geometry shows what the traits say
    for p in plans:
        pieces = [s for s in p.solids if s.kind != "wall"]
        polygons = [np.array(s.polygon) for s in pieces]
        if "round" in p.traits:
            assert any(len(q) >= 10 for q in polygons)
        if "legs" in p.traits:
            legs = [s for s in pieces if s.kind.endswith("-leg") and s.z1 > 0.6]
            tops = [s for s in pieces if s.kind in ("table", "desk", "round-table") and s.z0 > 0.6]
            assert legs and tops
        if "rotated" in p.traits:
            edges = [np.diff(q, axis=0) for q in polygons if len(q) == 4]
            angles = np.concatenate([np.arctan2(e[:, 1], e[:, 0]) for e in edges])
            assert (np.abs(np.sin(2 * angles)) > 0.05).any()
        if "slanted-walls" in p.traits:
            assert any(s.kind == "wall" and len(s.polygon) == 3 for s in p.solids)
        if "pillars" in p.traits:
            assert any(s.kind == "pillar" and s.z1 == pytest.approx(p.wall_height) for s in pieces)
        if "slam" in p.traits:
            assert p.state is not None and not p.solids
            assert {-1, 0, 1} <= set(np.unique(p.state).tolist())
        else:
            assert p.state is None
        if "hall" in p.traits:
            assert p.wall_height > 2.6


def test_recipe_is_scene_disjoint_with_every_family_in_each_split():
    from sos_bench.datasets import load_recipe

    recipe = load_recipe("sos-procedural-v2")
    v1 = load_recipe("sos-procedural-v1")
    splits = {name: recipe.split(name) for name in ("train", "val", "test")}
    scenes = {name: set(split.scenes) for name, split in splits.items()}
    assert not (
        scenes["train"] & scenes["val"]
        or scenes["train"] & scenes["test"]
        or scenes["val"] & scenes["test"]
    )
    for name, split in splits.items():
        assert len(split.scenes) == len(v1.split(name).scenes)
        assert split.episodes_per_scene == v1.split(name).episodes_per_scene
        assert all(s.startswith("procedural-v2:") for s in split.scenes)
    for name in ("val", "test"):
        seeds = [int(s.split(":")[1]) for s in splits[name].scenes]
        assert {procedural_v2_family(s) for s in seeds} == set(FAMILIES)
    # a scenes folder only moves file scenes
    assert recipe.split("test", scenes_dir="/elsewhere").scenes == splits["test"].scenes


def test_the_committed_v2_test_split_matches_the_generator():
    """Fast guard: every scene of the committed split is the mesh the generator makes now."""
    from sos_bench.datasets import load_recipe
    from sos_bench.episodes import read_episodes

    split = load_recipe("sos-procedural-v2").split("test")
    assert split.committed_path.exists(), "the committed v2 test split is missing"
    episodes, meta = read_episodes(split.committed_path)
    assert len(episodes) == 420 and meta.generator["dataset"] == "sos-procedural-v2"
    assert sorted(e["source"] for e in meta.scenes.values()) == sorted(split.scenes)
    for entry in meta.scenes.values():
        assert load_scene(entry["source"]).sha256 == entry["sha256"], entry["source"]


def test_the_committed_v2_test_split_is_reproduced_byte_for_byte(tmp_path):
    from sos_bench.datasets import load_recipe
    from sos_bench.episodes import file_sha256
    from sos_bench.episodes.generate import generate_episode_set, scene_jobs
    from sos_bench.episodes.sampling import SamplingParameters

    split = load_recipe("sos-procedural-v2").split("test")
    jobs = scene_jobs(
        list(split.scenes), split.episodes_per_scene, split.seed, "test", SamplingParameters()
    )
    out = tmp_path / "test.parquet"
    generate_episode_set(
        jobs,
        out,
        workers=2,
        progress=False,
        generator_info={"dataset": "sos-procedural-v2", "split": "test", "seed": split.seed},
    )
    assert file_sha256(out) == file_sha256(split.committed_path)
