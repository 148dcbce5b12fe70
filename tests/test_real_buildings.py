"""The buildings shipped with sos-bench (scenes/, package data) and the sos-real-v1 split on them.

A fresh clone or an installed package finds them with no environment variable and without
../shared/scenes; each keeps its license and SOURCE.txt; their bytes are those of the collection
in ../shared/scenes (so episode files made from there resolve here); the committed test split
was generated on them.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow.compute as pc
from shared_scenes import SCENES as SHARED

from sos_bench.datasets import PACKAGED_SCENES, load_recipe
from sos_bench.episodes import file_sha256, read_episodes, read_episodes_table
from sos_bench.episodes.generate import generate_episode_set, scene_jobs
from sos_bench.episodes.io import read_episodes_metadata
from sos_bench.episodes.resolve import load_episode_scene, scene_roots
from sos_bench.episodes.sampling import SamplingParameters

REPO = Path(__file__).resolve().parents[1]
LICENSE_NAMES = ("LICENSE", "licence.txt")
LICENSES = {"MIT-0", "MIT", "BSD", "Apache-2.0", "CC-BY-1.0"}
# Written for this repository (upstream declares the license in a package manifest only).
LICENSES_WRITTEN_HERE = {
    "willow_garage_full_5cm/LICENSE",
    "upenn_levine_lobby/LICENSE",
    "nav2_depot/LICENSE",
}


def _folders() -> list[Path]:
    return sorted(p for p in PACKAGED_SCENES.iterdir() if p.is_dir())


def _declared_license(folder: Path) -> str:
    match = re.search(r"^license: (\S+)", (folder / "SOURCE.txt").read_text(), re.M)
    assert match, f"{folder.name}/SOURCE.txt names no license"
    return match.group(1)


def test_the_shipped_buildings_are_the_recipes_and_each_has_its_license_and_source():
    split = load_recipe("sos-real-v1").split("test")
    assert {f.name for f in _folders()} == {Path(s).parts[0] for s in split.sources}
    readme = (PACKAGED_SCENES / "README.md").read_text()
    top_readme = (REPO / "README.md").read_text()
    for folder in _folders():
        licenses = [folder / n for n in LICENSE_NAMES if (folder / n).is_file()]
        assert licenses, f"{folder.name} has no license file"
        assert all(p.stat().st_size > 100 for p in licenses)
        declared = _declared_license(folder)
        assert declared in LICENSES, (folder.name, declared)
        row = next(line for line in readme.splitlines() if line.startswith(f"| {folder.name} |"))
        assert row.endswith(f"| {declared} |"), row
        assert folder.name in top_readme, f"README.md does not attribute {folder.name}"
        # every file is accounted for: upstream ones with the sha256 SOURCE.txt records
        source = (folder / "SOURCE.txt").read_text()
        recorded = dict(
            re.findall(r"local_file: (\S+)\n\s+size_bytes: \d+\n\s+sha256: (\w+)", source)
        )
        for path in sorted(folder.iterdir()):
            if path.name in ("SOURCE.txt", "LICENSE"):
                continue
            assert f"local_file: {path.name}" in source, f"{path} is not in its SOURCE.txt"
            if path.name in recorded:
                assert file_sha256(path) == recorded[path.name], path


def test_the_shipped_buildings_are_byte_identical_to_the_shared_collection():
    written_here = []
    for folder in _folders():
        for path in sorted(folder.iterdir()):
            shared = SHARED / folder.name / path.name
            if not shared.exists():
                written_here.append(f"{folder.name}/{path.name}")
                continue
            assert path.read_bytes() == shared.read_bytes(), path
    assert set(written_here) == LICENSES_WRITTEN_HERE


def test_the_recipe_finds_the_shipped_buildings_without_a_variable(monkeypatch, tmp_path):
    monkeypatch.delenv("SOS_BENCH_SCENES_DIR", raising=False)
    packaged = Path(os.path.realpath(PACKAGED_SCENES))
    split = load_recipe("sos-real-v1").split("test")
    assert len(split.scenes) == 9
    for scene in split.scenes:
        assert Path(os.path.realpath(scene)).is_relative_to(packaged), scene
        assert Path(scene).is_file(), scene
    # the packaged folder is a scene root, with or without the recipe named
    assert packaged in scene_roots(dataset="sos-real-v1")
    assert packaged in scene_roots()
    # --scenes-dir and $SOS_BENCH_SCENES_DIR still move them
    assert load_recipe("sos-real-v1").split("test", scenes_dir="/x").scenes[0].startswith("/x/")
    monkeypatch.setenv("SOS_BENCH_SCENES_DIR", str(tmp_path))
    assert load_recipe("sos-real-v1").split("test").scenes[0].startswith(str(tmp_path) + "/")


def test_the_committed_split_resolves_from_a_copy_of_the_package_without_shared(tmp_path):
    """The package copied as a wheel lays it out (links resolved into files) to a folder with
    no ../shared beside it, run with no variable: every scene of the committed split loads,
    from the copy, with the sha256 its episodes were generated on."""
    site = tmp_path / "site"
    shutil.copytree(
        REPO / "sos_bench", site / "sos_bench", ignore=shutil.ignore_patterns("__pycache__")
    )
    (tmp_path / "work").mkdir()
    script = """
import json, sys
from pathlib import Path
import sos_bench
from sos_bench.datasets import load_recipe, shared_scenes_dir
from sos_bench.episodes.io import read_episodes_metadata
from sos_bench.episodes.resolve import load_episode_scene
split = load_recipe("sos-real-v1").split("test")
meta = read_episodes_metadata(split.committed_path)
print(json.dumps({
    "package": sos_bench.__file__, "shared": shared_scenes_dir().exists(),
    "scenes": {sid: load_episode_scene(meta, sid).source for sid in meta.scenes},
}))
"""
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("SOS_BENCH_DATASETS", "SOS_BENCH_SCENES_DIR")
    }
    env["PYTHONPATH"] = str(site)
    done = subprocess.run(
        [sys.executable, "-c", script],
        cwd=tmp_path / "work",
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.splitlines()[-1])
    assert Path(out["package"]).is_relative_to(site)
    assert out["shared"] is False
    assert len(out["scenes"]) == 9
    for source in out["scenes"].values():
        assert Path(source).resolve().is_relative_to(site / "sos_bench" / "data" / "scenes")


def test_the_committed_real_test_split_matches_the_shipped_buildings():
    split = load_recipe("sos-real-v1").split("test")
    assert split.committed_path.exists(), "the committed sos-real-v1 test split is missing"
    meta = read_episodes_metadata(split.committed_path)
    assert meta.generator["dataset"] == "sos-real-v1" and meta.generator["seed"] == split.seed
    assert sorted(e["source"] for e in meta.scenes.values()) == sorted(split.sources)
    episodes, _ = read_episodes(split.committed_path)
    assert len(episodes) == len(split.scenes) * split.episodes_per_scene == 270
    for scene_id in meta.scenes:  # loads through the recipe's root; checks the sha256
        assert load_episode_scene(meta, scene_id).scene_id == scene_id


def test_one_building_of_the_committed_real_test_split_is_reproduced(tmp_path):
    """The whole split takes about 3 minutes to generate on 2 cores; one building (its own
    seed of the split's SeedSequence, so the same episodes) is regenerated here: the
    bookstore, a mesh, 9 s (intel.yaml took 17 s; a ROS map's rows are regenerated by
    tests/test_surface_dataset.py, intel's surface targets)."""
    split = load_recipe("sos-real-v1").split("test")
    index = split.sources.index("aws_bookstore_3d/bookstore_collision.glb")
    jobs = scene_jobs(
        list(split.scenes),
        split.episodes_per_scene,
        split.seed,
        "test",
        SamplingParameters(),
        sources=list(split.sources),
    )
    out = tmp_path / "bookstore.parquet"
    generate_episode_set(
        [jobs[index]],
        out,
        workers=1,
        progress=False,
        generator_info={"dataset": "sos-real-v1", "split": "test", "seed": split.seed},
    )
    mine, meta = read_episodes_table(out)
    committed, committed_meta = read_episodes_table(split.committed_path)
    (scene_id,) = meta.scenes
    assert meta.scenes[scene_id] == committed_meta.scenes[scene_id]
    expected = committed.filter(pc.equal(committed["scene_id"], scene_id))
    assert expected.num_rows == split.episodes_per_scene
    assert mine.equals(expected)
