"""Episode generation: the sampling rules on every row, determinism, resume, the committed split."""

import math

import numpy as np
import pytest

from sos_bench.datasets import load_recipe
from sos_bench.episodes import file_sha256, read_episodes
from sos_bench.episodes import generate as generate_mod
from sos_bench.episodes.generate import generate_episode_set, scene_jobs
from sos_bench.episodes.sampling import SamplingParameters
from sos_bench.geodesics import polyline_length
from sos_bench.grid import compute_grid
from sos_bench.groundtruth import resample_polyline
from sos_bench.raycast import RayCaster
from sos_bench.scenes import load_scene
from sos_bench.spec import DEFAULT_SPEC
from sos_bench.visibility import candidate_set, observable

SCENES = ["procedural:3", "procedural:11"]


@pytest.fixture(scope="module")
def small_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("gen") / "eps.parquet"
    jobs = scene_jobs(SCENES, 6, seed=7, split="custom", params=SamplingParameters())
    report = generate_episode_set(jobs, out, workers=1, progress=False)
    return out, report


def test_every_row_obeys_the_sampling_rules(small_set):
    out, report = small_set
    episodes, meta = read_episodes(out)
    assert report.episodes == len(episodes) == 12
    assert sorted(meta.scenes) == ["procedural-11", "procedural-3"]
    spec = meta.spec
    for scene_id in meta.scenes:
        scene = load_scene(meta.scenes[scene_id]["source"])
        assert scene.sha256 == meta.scenes[scene_id]["sha256"]
        grid = compute_grid(scene, spec)
        caster = RayCaster.from_scene(scene)
        for e in [e for e in episodes if e.scene_id == scene_id]:
            s, t = e.start_position, e.target_position
            d = math.hypot(t[0] - s[0], t[1] - s[1])
            assert 3.5 <= d <= 4.5 and e.euclidean_distance == pytest.approx(d)
            assert 1.1 <= e.geodesic_ratio <= 1.5
            assert e.geodesic_ratio == pytest.approx(e.geodesic_distance / d)
            assert spec.target_height_min <= t[2] - grid.floor_height <= spec.target_height_max
            assert 0 <= e.start_yaw < 2 * math.pi
            # not observable from S at any yaw (checked with the pose rule, 1 degree apart)
            yaws = np.radians(np.arange(360))
            poses = np.column_stack([np.full(360, s[0]), np.full(360, s[1]), yaws])
            assert not observable(caster, poses, t, grid.floor_height, spec).any()
            # S and T on the same island; the paths start at S and stay navigable
            (rs,), (cs,) = grid.world_to_cell(s[None, :2])
            (rt,), (ct,) = grid.world_to_cell(t[None, :2])
            assert grid.islands[rs, cs] == grid.islands[rt, ct] > 0
            for path, length in (
                (e.inspection_path, e.inspection_path_length),
                (e.navigation_path, e.navigation_path_length),
            ):
                assert np.allclose(path[0], s[:2])
                assert polyline_length(path) == pytest.approx(length)
                pts, _ = resample_polyline(path, 0.01)
                assert grid.is_free(pts).all()
            assert e.geodesic_distance == pytest.approx(e.navigation_path_length)
            # the inspection goal sees the target, and the path ends there
            G = candidate_set(grid, caster, t, spec)
            (rg,), (cg,) = grid.world_to_cell(e.inspection_goal[None, :2])
            assert G[rg, cg] and np.allclose(e.inspection_path[-1], e.inspection_goal[:2])
            assert e.visible_cell_count == G.sum()
            # the inspection path is never longer than walking the navigation path until T is
            # visible (up to where that point's cell centre lies: half a cell diagonal)
            assert e.inspection_path_length <= e.navigation_visible_length + 0.036
            assert e.navigation_visible_length <= e.navigation_path_length


def test_same_bytes_whatever_the_worker_count(small_set, tmp_path):
    out, _ = small_set
    jobs = scene_jobs(SCENES, 6, seed=7, split="custom", params=SamplingParameters())
    generate_episode_set(jobs, tmp_path / "two.parquet", workers=2, progress=False)
    assert file_sha256(tmp_path / "two.parquet") == file_sha256(out)
    other = scene_jobs(SCENES, 6, seed=8, split="custom", params=SamplingParameters())
    generate_episode_set(other, tmp_path / "seed8.parquet", workers=1, progress=False)
    assert file_sha256(tmp_path / "seed8.parquet") != file_sha256(out)


def test_resume_after_an_interrupted_run_gives_the_same_bytes(small_set, tmp_path, monkeypatch):
    out, _ = small_set
    target = tmp_path / "resumed.parquet"
    jobs = scene_jobs(SCENES, 6, seed=7, split="custom", params=SamplingParameters())
    real = generate_mod.scene_part_bytes
    calls = []

    def killed_on_second(job):
        calls.append(job.index)
        if job.index == 1:
            raise KeyboardInterrupt
        return real(job)

    monkeypatch.setattr(generate_mod, "scene_part_bytes", killed_on_second)
    with pytest.raises(KeyboardInterrupt):
        generate_episode_set(jobs, target, workers=1, progress=False)
    assert not target.exists()  # never half a file
    assert (tmp_path / "resumed.parquet.parts" / "00000.parquet").exists()
    monkeypatch.setattr(generate_mod, "scene_part_bytes", real)
    report = generate_episode_set(jobs, target, workers=1, progress=False)
    assert report.reused_scenes == 1
    assert file_sha256(target) == file_sha256(out)
    assert not (tmp_path / "resumed.parquet.parts").exists()


def test_metadata_records_spec_parameters_and_rejections(small_set):
    out, _ = small_set
    _, meta = read_episodes(out)
    assert meta.spec == DEFAULT_SPEC
    assert meta.generator["sampling"]["min_ratio"] == 1.1
    assert meta.generator["episodes_per_scene"] == 6
    rejections = meta.generator["rejections"]["procedural-3"]
    assert set(rejections) == {"distance", "ratio", "visible_at_start", "no_goal", "never_visible"}
    assert rejections["distance"] > 0


def test_a_scene_too_small_for_the_rules_fails_with_a_clear_message(tmp_path):
    from sos_bench.errors import SosBenchError

    jobs = scene_jobs(
        ["procedural:3"],
        1,
        seed=0,
        split="custom",
        params=SamplingParameters(min_distance=40, max_distance=45, max_attempts=50),
    )
    with pytest.raises(SosBenchError, match="no episode found in 50 attempts"):
        generate_episode_set(jobs, tmp_path / "x.parquet", workers=1, progress=False)
    assert not (tmp_path / "x.parquet").exists()


def test_the_committed_test_split_is_reproduced_byte_for_byte(tmp_path):
    split = load_recipe("sos-procedural-v1").split("test")
    assert split.committed_path.exists(), "the committed test split is missing"
    assert len(split.scenes) == 14 and split.episodes_per_scene == 30
    jobs = scene_jobs(
        list(split.scenes), split.episodes_per_scene, split.seed, "test", SamplingParameters()
    )
    out = tmp_path / "test.parquet"
    generate_episode_set(
        jobs,
        out,
        workers=2,
        progress=False,
        generator_info={"dataset": "sos-procedural-v1", "split": "test", "seed": split.seed},
    )
    assert file_sha256(out) == file_sha256(split.committed_path)


def test_recipe_splits_are_scene_disjoint():
    recipe = load_recipe("sos-procedural-v1")
    sets = {name: set(recipe.split(name).scenes) for name in ("train", "val", "test")}
    assert len(sets["train"]) == 72 and len(sets["val"]) == 14 and len(sets["test"]) == 14
    assert not (sets["train"] & sets["val"]) and not (sets["train"] & sets["test"])
    assert not (sets["val"] & sets["test"])


def test_real_recipe_lists_existing_scenes_and_generates_on_one(tmp_path):
    split = load_recipe("sos-real-v1").split("test")
    missing = [s for s in split.scenes if not __import__("pathlib").Path(s).exists()]
    assert not missing, f"scenes of sos-real-v1 missing (the shipped scenes/): {missing}"
    jobs = scene_jobs([split.scenes[0]], 2, seed=0, split="test", params=SamplingParameters())
    report = generate_episode_set(jobs, tmp_path / "real.parquet", workers=1, progress=False)
    _, meta = read_episodes(tmp_path / "real.parquet")
    assert report.episodes == 2 and list(meta.scenes) == ["small_house_collision"]


def test_scenes_dir_environment_variable_moves_a_recipes_real_scenes(monkeypatch, tmp_path):
    from sos_bench.datasets import load_recipe

    monkeypatch.setenv("SOS_BENCH_SCENES_DIR", str(tmp_path))
    split = load_recipe("sos-real-v1").split("test")
    assert split.scenes and all(s.startswith(str(tmp_path) + "/") for s in split.scenes)
    assert load_recipe("sos-real-v1").split("test", scenes_dir="/x").scenes[0].startswith("/x/")
    assert load_recipe("sos-procedural-v1").split("test").scenes[0].startswith("procedural:")


def test_a_recipe_episode_file_records_portable_scene_sources(tmp_path, monkeypatch):
    """Episodes of a recipe with a scenes root record each scene as the recipe names it (the
    path below the root), never this machine's path, and load through the root wherever it is."""
    import json

    import trimesh
    from click.testing import CliRunner

    from sos_bench.cli import main
    from sos_bench.episodes.resolve import load_episode_scene
    from sos_bench.errors import SosBenchError
    from sos_bench.scenes.procedural import procedural_scene

    recipes, scenes = tmp_path / "datasets", tmp_path / "scenes"
    (scenes / "apt").mkdir(parents=True)
    recipes.mkdir()
    v = np.asarray(procedural_scene(3).vertices)
    mesh = trimesh.Trimesh(
        vertices=np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1),
        faces=procedural_scene(3).faces,
        process=False,
    )
    (scenes / "apt" / "apartment.glb").write_bytes(mesh.export(file_type="glb"))
    (recipes / "mini.json").write_text(
        json.dumps(
            {
                "name": "mini",
                "scenes_root": "scenes",
                "splits": {
                    "test": {"scenes": ["apt/apartment.glb"], "episodes_per_scene": 2, "seed": 1}
                },
            }
        )
    )
    monkeypatch.setenv("SOS_BENCH_DATASETS", str(recipes))
    monkeypatch.delenv("SOS_BENCH_SCENES_DIR", raising=False)
    out = tmp_path / "mini.parquet"
    result = CliRunner().invoke(
        main,
        [
            "generate",
            "--dataset",
            "mini",
            "--split",
            "test",
            "--out",
            str(out),
            "--workers",
            "1",
            "--quiet",
        ],
    )
    assert result.exit_code == 0, result.output
    _, meta = read_episodes(out)
    ((scene_id, entry),) = meta.scenes.items()
    assert entry["source"] == "apt/apartment.glb"
    assert str(tmp_path) not in json.dumps(meta.to_dict())
    assert load_episode_scene(meta, scene_id).sha256 == entry["sha256"]  # via the recipe's root
    moved = tmp_path / "elsewhere"
    scenes.rename(moved)
    with pytest.raises(SosBenchError):
        load_episode_scene(meta, scene_id)
    assert load_episode_scene(meta, scene_id, scenes_dir=moved).sha256 == entry["sha256"]
    monkeypatch.setenv("SOS_BENCH_SCENES_DIR", str(moved))
    assert load_episode_scene(meta, scene_id).sha256 == entry["sha256"]
