"""Habitat interoperability: frames and quaternions, the PointNav-v1 layout, a round trip through
habitat's format on a y-up glTF scene, foreign habitat datasets, and the CLI commands."""

from __future__ import annotations

import copy
import gzip
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from sos_bench.cli.interop import export_command, import_command
from sos_bench.episodes import read_episodes
from sos_bench.episodes.generate import generate_episode_set, scene_jobs
from sos_bench.episodes.sampling import SamplingParameters
from sos_bench.grid import compute_grid
from sos_bench.interop.habitat import (
    DROP_RULES,
    FLAG_RULES,
    export_habitat,
    habitat_rotation_to_yaw,
    habitat_to_z_up,
    import_habitat,
    read_json_gz,
    yaw_to_habitat_rotation,
    z_up_to_habitat,
)
from sos_bench.scenes import load_scene
from sos_bench.scenes.meshes import detect_up_axis, y_up_to_z_up
from sos_bench.scenes.procedural import procedural_scene

# the fields habitat-lab's NavigationEpisode accepts (it is an attrs class: others are errors)
HABITAT_EPISODE_FIELDS = {
    "episode_id",
    "scene_id",
    "scene_dataset_config",
    "additional_obj_config_paths",
    "start_position",
    "start_rotation",
    "info",
    "goals",
    "start_room",
    "shortest_paths",
}


def quaternion_matrix(q) -> np.ndarray:
    """Rotation matrix of a unit quaternion [x, y, z, w] (the textbook formula)."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def angle_diff(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def write_y_up_glb(scene, path: Path) -> None:
    v = np.asarray(scene.vertices)
    y_up = np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1)  # (x, y, z) -> (x, z, -y)
    path.write_bytes(
        trimesh.Trimesh(vertices=y_up, faces=scene.faces, process=False).export(file_type="glb")
    )


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A y-up glTF of procedural apartment 3, 4 episodes generated on it, and their export."""
    root = tmp_path_factory.mktemp("habitat")
    scenes = root / "scenes"
    scenes.mkdir()
    glb = scenes / "apartment.glb"
    original = procedural_scene(3)
    write_y_up_glb(original, glb)
    episodes_file = root / "episodes.parquet"
    jobs = scene_jobs([str(glb)], 4, seed=5, split="val", params=SamplingParameters())
    generate_episode_set(jobs, episodes_file, workers=1, progress=False)
    out = root / "habitat"
    report = export_habitat(episodes_file, out)
    return {
        "root": root,
        "scenes": scenes,
        "glb": glb,
        "original": original,
        "episodes": episodes_file,
        "out": out,
        "report": report,
    }


# ------------------------------------------------------------------------------------ frames


def test_frame_conversion_is_the_proper_rotation_of_the_spec():
    m = z_up_to_habitat(np.eye(3))  # rows: images of the unit vectors
    assert np.linalg.det(m) == pytest.approx(1.0)  # a rotation: handedness and winding kept
    assert np.allclose(z_up_to_habitat([0, 0, 1]), [0, 1, 0])  # our up is habitat's up
    assert np.allclose(z_up_to_habitat([1, 2, 3]), [1, 3, -2])
    p = np.random.default_rng(0).normal(size=(50, 3))
    assert np.array_equal(habitat_to_z_up(z_up_to_habitat(p)), p)
    # importing is exactly the y-up mesh conversion of docs/spec.md
    assert np.array_equal(habitat_to_z_up(p), y_up_to_z_up(p))


def test_start_rotation_turns_habitat_forward_to_our_heading():
    yaws = np.concatenate(
        [
            np.linspace(0, 2 * np.pi, 73, endpoint=False),
            np.random.default_rng(1).uniform(0, 2 * np.pi, 50),
        ]
    )
    for yaw in yaws:
        q = yaw_to_habitat_rotation(yaw)
        assert np.linalg.norm(q) == pytest.approx(1.0)
        assert q[0] == 0.0 and q[2] == 0.0  # a pure rotation about habitat's up (+y)
        forward = quaternion_matrix(q) @ np.array([0.0, 0.0, -1.0])
        heading = z_up_to_habitat([math.cos(yaw), math.sin(yaw), 0.0])
        assert np.allclose(forward, heading, atol=1e-12), yaw
        assert angle_diff(habitat_rotation_to_yaw(q), yaw) < 1e-12
        assert angle_diff(habitat_rotation_to_yaw(-np.asarray(q)), yaw) < 1e-12  # q ~ -q
    # anchors: facing our +y is habitat's default (identity), facing our +x is habitat's +x
    assert np.allclose(yaw_to_habitat_rotation(math.pi / 2), [0, 0, 0, 1])
    assert np.allclose(quaternion_matrix(yaw_to_habitat_rotation(0.0)) @ [0, 0, -1], [1, 0, 0])
    # habitat-lab's generator writes [0, sin(a/2), 0, cos(a/2)]: our yaw is a + pi/2, so a left
    # turn (a growing, habitat's TURN_LEFT about +y) is a growing yaw (counter-clockwise)
    for a in (0.0, 0.3, 2.0, 4.0, 6.0):
        q = [0.0, math.sin(a / 2), 0.0, math.cos(a / 2)]
        assert angle_diff(habitat_rotation_to_yaw(q), a + math.pi / 2) < 1e-12


def test_y_up_gltf_loads_without_a_flag(work):
    raw = trimesh.load(str(work["glb"]), force="scene", process=False).to_geometry()
    assert detect_up_axis(np.asarray(raw.vertices), np.asarray(raw.faces)) == "y"
    scene = load_scene(str(work["glb"]))
    original = work["original"]
    assert np.array_equal(scene.faces, original.faces)
    assert np.abs(scene.vertices - original.vertices).max() < 1e-6
    assert scene.floor_height == pytest.approx(original.floor_height, abs=1e-6)


# ------------------------------------------------------------------------------------ export


def test_export_writes_habitat_pointnav_layout(work):
    out, report = work["out"], work["report"]
    episodes, meta = read_episodes(work["episodes"])
    stub = out / "val" / "val.json.gz"
    content = out / "val" / "content" / "apartment.json.gz"
    assert report.split_files == {"val": stub} and report.content_files["val"] == {
        "apartment": content
    }
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()) == [
        "val/content/apartment.json.gz",
        "val/val.json.gz",
    ]
    assert report.warnings == [] and report.scenes == {"apartment": "apartment.glb"}
    head = read_json_gz(stub)
    assert head["episodes"] == [] and head["sos_bench"]["spec"] == meta.spec.to_dict()
    # habitat-lab reads content/ because it exists beside the split file
    assert (Path(os.path.dirname(str(stub))) / "content").is_dir()
    rows = read_json_gz(content)["episodes"]
    assert [r["episode_id"] for r in rows] == [e.episode_id for e in episodes]
    for row, e in zip(rows, episodes, strict=True):
        assert set(row) <= HABITAT_EPISODE_FIELDS
        assert os.path.splitext(os.path.basename(row["scene_id"]))[0] == "apartment"
        s, t = e.start_position, e.target_position
        assert row["start_position"] == [s[0], s[2], -s[1]]
        assert row["goals"] == [{"position": [t[0], s[2], -t[1]], "radius": 0.2}]
        info = row["info"]
        assert info["geodesic_distance"] == e.geodesic_distance
        assert info["target_height"] == pytest.approx(t[2] - s[2])
        assert info["inspection_path_length"] == e.inspection_path_length
        assert info["navigation_visible_length"] == e.navigation_visible_length
        assert info["visible_cell_count"] == e.visible_cell_count and info["seed"] == e.seed
        assert np.allclose(info["inspection_goal"], z_up_to_habitat(e.inspection_goal))


def test_export_bytes_are_reproducible(work, tmp_path):
    export_habitat(work["episodes"], tmp_path / "again")
    for name in ("val/val.json.gz", "val/content/apartment.json.gz"):
        a = (work["out"] / name).read_bytes()
        assert a == (tmp_path / "again" / name).read_bytes()
        assert a[4:8] == b"\0\0\0\0"  # gzip mtime 0
        text = gzip.decompress(a).decode()
        assert text == json.dumps(json.loads(text), sort_keys=True, separators=(",", ":"))


# ------------------------------------------------------------------------------- round trip


def test_round_trip_gives_the_same_episodes(work, tmp_path):
    back = tmp_path / "back.parquet"
    report = import_habitat(work["out"] / "val" / "val.json.gz", work["scenes"], back)
    assert report.episodes_read == report.episodes_written == 4
    assert all(not ids for ids in report.dropped.values())
    assert all(not ids for ids in report.flagged.values())
    assert report.spec_from_file and report.target_heights == {"info": 4, "fixed": 0, "drawn": 0}
    original, meta0 = read_episodes(work["episodes"])
    imported, meta1 = read_episodes(back)
    assert meta1.scenes == meta0.scenes  # the same file, the same sha256
    assert meta1.spec == meta0.spec
    assert [e.episode_id for e in imported] == [e.episode_id for e in original]
    for a, b in zip(original, imported, strict=True):
        assert (a.scene_id, a.split, a.seed) == (b.scene_id, b.split, b.seed)
        for name in ("start_position", "target_position", "inspection_goal"):
            assert np.abs(getattr(a, name) - getattr(b, name)).max() <= 1e-6, name
        assert angle_diff(a.start_yaw, b.start_yaw) < 1e-9
        for name in (
            "inspection_path_length",
            "navigation_path_length",
            "geodesic_distance",
            "navigation_visible_length",
            "euclidean_distance",
            "geodesic_ratio",
        ):
            assert abs(getattr(a, name) - getattr(b, name)) <= 1e-6, name
        assert a.visible_cell_count == b.visible_cell_count
        assert np.allclose(a.inspection_path, b.inspection_path, atol=1e-6)


# --------------------------------------------------------------------------- foreign datasets


def _foreign_dataset(work, root: Path) -> tuple[Path, Path]:
    """A habitat-style file (episodes inline, no sos-bench info, ids '0'..) with one episode per
    rule to exercise, and the scenes_dir it needs (the scene below data/scene_datasets/mine)."""
    scenes_dir = root / "scene_datasets"
    (scenes_dir / "mine").mkdir(parents=True)
    (scenes_dir / "mine" / "apartment.glb").write_bytes(work["glb"].read_bytes())
    rows = read_json_gz(work["out"] / "val" / "content" / "apartment.json.gz")["episodes"]
    grid = compute_grid(load_scene(str(work["glb"])))
    base = rows[0]
    s0 = habitat_to_z_up(base["start_position"])
    (r0,), (c0,) = grid.world_to_cell(s0[None, :2])
    island = grid.islands[r0, c0]

    def row(episode_id, source=base, start=None, goal=None):
        r = {k: copy.deepcopy(v) for k, v in source.items() if k != "info"}
        r["episode_id"] = episode_id
        r["scene_id"] = "data/scene_datasets/mine/apartment.glb"
        if start is not None:
            r["start_position"] = z_up_to_habitat(start).tolist()
        if goal is not None:
            r["goals"] = [{"position": z_up_to_habitat(goal).tolist(), "radius": 0.2}]
        return r

    # a blocked cell whose right neighbour is a free cell of the start's island: 0.05 m off
    blocked = ~grid.free[:, :-1] & (grid.islands[:, 1:] == island)
    br, bc = map(int, np.argwhere(blocked)[0])
    snapped_start = np.append(grid.cell_centers(br, bc), s0[2])
    # a free cell of the same island about 1.5 m from S: closer than our 3.5 m minimum
    rr, cc = np.nonzero(grid.islands == island)
    centres = grid.cell_centers(rr, cc)
    near = centres[np.argmin(np.abs(np.hypot(*(centres - s0[:2]).T) - 1.5))]
    episodes = [
        row("0"),  # plain, kept
        row("1", source=rows[1]),  # plain, kept
        row("2", start=s0 + np.array([0, 0, 3.0])),  # another storey
        row("3", start=s0 + np.array([-100.0, 0, 0])),  # far off the grid
        row("4", start=snapped_start),  # snapped
        row("5", goal=np.append(near, s0[2])),  # too close
        row("1", source=rows[2]),  # duplicate id
    ]
    path = root / "val.json.gz"
    path.write_bytes(gzip.compress(json.dumps({"episodes": episodes}).encode()))
    return path, scenes_dir


def test_import_foreign_dataset_reports_rules(work, tmp_path):
    path, scenes_dir = _foreign_dataset(work, tmp_path)
    out = tmp_path / "imported.parquet"
    report = import_habitat(path, scenes_dir, out, target_height=1.0)
    sid = "apartment"
    assert set(report.dropped) == set(DROP_RULES) and set(report.flagged) == set(FLAG_RULES)
    assert report.dropped["other_floor"] == [f"{sid}:2"]
    assert report.dropped["start_not_navigable"] == [f"{sid}:3"]
    assert report.dropped["duplicate_id"] == [f"{sid}:1"]
    assert report.flagged["start_snapped"] == [f"{sid}:4"]
    assert f"{sid}:5" in report.flagged["distance"]
    assert report.episodes_read == 7 and report.target_heights["fixed"] == report.episodes_written
    episodes, meta = read_episodes(out)
    by_id = {e.episode_id: e for e in episodes}
    assert sorted(by_id) == [f"{sid}:0", f"{sid}:1", f"{sid}:4", f"{sid}:5"]
    assert report.episodes_written == 4 and meta.generator["imported_from"] == str(path)
    assert meta.scenes[sid]["source"] == str(scenes_dir / "mine" / "apartment.glb")
    grid = compute_grid(load_scene(meta.scenes[sid]["source"]))
    for e in episodes:
        assert e.target_position[2] == pytest.approx(grid.floor_height + 1.0)
        assert e.split == "val"
    snapped = by_id[f"{sid}:4"].start_position
    assert grid.is_free(snapped[None, :2])[0]
    (r,), (c,) = grid.world_to_cell(snapped[None, :2])
    assert np.allclose(snapped[:2], grid.cell_centers(r, c))  # a free cell centre
    original, _ = read_episodes(work["episodes"])
    # the plain episode: same start, yaw and target floor point as the original
    assert np.allclose(by_id[f"{sid}:0"].start_position, original[0].start_position)
    assert angle_diff(by_id[f"{sid}:0"].start_yaw, original[0].start_yaw) < 1e-9
    assert np.allclose(by_id[f"{sid}:0"].target_position[:2], original[0].target_position[:2])


def test_import_drops_rows_without_ground_truth(tmp_path):
    """Two rooms split by a full wall and a closed pillar, as a y-up glTF: a target in the other
    room is unreachable, one inside the pillar is seen from nowhere; a target at the start has
    no distance. Those rows are dropped and listed; the valid one is kept."""
    from sos_bench.scenes.analytic import room_walls, scene_from_boxes

    boxes = room_walls(0, 0, 4, 3) + room_walls(4.1, 0, 8.1, 3) + [((1.0, 1.0, 0), (1.6, 1.6, 2.5))]
    scene = scene_from_boxes("two-rooms", (-0.1, -0.1), (8.2, 3.1), boxes)
    write_y_up_glb(scene, tmp_path / "two-rooms.glb")
    start = [3.025, 2.025, 0.0]

    def episode(episode_id, goal_xy):
        return {
            "episode_id": episode_id,
            "scene_id": "two-rooms.glb",
            "start_position": z_up_to_habitat(start).tolist(),
            "start_rotation": [0.0, 0.0, 0.0, 1.0],
            "info": {"geodesic_distance": 1.0},
            "goals": [{"position": z_up_to_habitat([*goal_xy, 0.0]).tolist(), "radius": 0.2}],
        }

    data = {
        "episodes": [
            episode("0", (6.025, 1.525)),
            episode("1", (1.3, 1.3)),
            episode("2", start[:2]),
            episode("3", (0.525, 0.525)),
        ]
    }
    path = tmp_path / "val.json.gz"
    path.write_bytes(gzip.compress(json.dumps(data).encode()))
    report = import_habitat(path, tmp_path, tmp_path / "out.parquet", target_height=1.0)
    assert report.dropped["target_unreachable"] == ["two-rooms:0"]
    assert report.dropped["no_goal"] == ["two-rooms:1"]
    assert report.dropped["zero_distance"] == ["two-rooms:2"]
    assert "two-rooms:3" in report.flagged["distance"]
    episodes, _ = read_episodes(tmp_path / "out.parquet")
    assert [e.episode_id for e in episodes] == ["two-rooms:3"]
    e = episodes[0]
    assert np.allclose(e.start_position, start) and e.start_yaw == pytest.approx(math.pi / 2)
    assert np.allclose(e.target_position, [0.525, 0.525, 1.0])
    # nothing importable: an error, and no file
    data["episodes"] = data["episodes"][:3]
    path.write_bytes(gzip.compress(json.dumps(data).encode()))
    from sos_bench.errors import SosBenchError

    with pytest.raises(SosBenchError, match="none of its 3 episodes"):
        import_habitat(path, tmp_path, tmp_path / "none.parquet", target_height=1.0)
    assert not (tmp_path / "none.parquet").exists()


def test_import_draws_target_heights_per_episode_from_the_seed(work, tmp_path):
    path, scenes_dir = _foreign_dataset(work, tmp_path)

    def heights(seed, name):
        import_habitat(path, scenes_dir, tmp_path / name, seed=seed)
        episodes, meta = read_episodes(tmp_path / name)
        floor = episodes[0].start_position[2]
        return ({e.episode_id: (e.target_position[2] - floor, e.seed) for e in episodes}, meta.spec)

    a, spec = heights(3, "a.parquet")
    b, _ = heights(3, "b.parquet")
    c, _ = heights(4, "c.parquet")
    assert a == b and (tmp_path / "a.parquet").read_bytes() == (tmp_path / "b.parquet").read_bytes()
    assert all(spec.target_height_min <= h <= spec.target_height_max for h, _ in a.values())
    assert all(a[k][0] != c[k][0] and a[k][1] != c[k][1] for k in a)
    seeds = {k: s for k, (_, s) in a.items()}
    assert len(set(seeds.values())) == len(seeds)
    # episode k draws from SeedSequence(seed).spawn(n)[k]: the kept episodes keep their k
    expected = [
        int(s.generate_state(1, np.uint64)[0] >> np.uint64(1))
        for s in np.random.SeedSequence(3).spawn(7)
    ]
    assert seeds["apartment:0"] == expected[0] and seeds["apartment:4"] == expected[4]
    h0 = np.random.default_rng(expected[0]).uniform(spec.target_height_min, spec.target_height_max)
    assert a["apartment:0"][0] == pytest.approx(h0)


def test_import_refuses_missing_scenes_and_bad_files(work, tmp_path):
    from sos_bench.errors import SceneError, SchemaError

    with pytest.raises(SceneError, match="scene file not found"):
        import_habitat(work["out"] / "val" / "val.json.gz", tmp_path, tmp_path / "x.parquet")
    bad = tmp_path / "bad.json.gz"
    bad.write_bytes(gzip.compress(b'{"episodes": [{"episode_id": "0"}]}'))
    with pytest.raises(SchemaError, match="lacks the field"):
        import_habitat(bad, work["scenes"], tmp_path / "x.parquet")
    assert not (tmp_path / "x.parquet").exists()


def test_export_of_a_procedural_scene_writes_a_y_up_copy(tmp_path):
    episodes_file = tmp_path / "proc.parquet"
    jobs = scene_jobs(["procedural:3"], 2, seed=1, split="test", params=SamplingParameters())
    generate_episode_set(jobs, episodes_file, workers=1, progress=False)
    plain = export_habitat(episodes_file, tmp_path / "plain")
    assert len(plain.warnings) == 1 and "--scenes-out" in plain.warnings[0]
    report = export_habitat(
        episodes_file, tmp_path / "hab", scenes_out=tmp_path / "scenes", scene_prefix="sos/"
    )
    glb = tmp_path / "scenes" / "procedural-3.glb"
    assert report.written_scenes == {"procedural-3": glb} and report.warnings == []
    rows = read_json_gz(tmp_path / "hab/test/content/procedural-3.json.gz")["episodes"]
    assert {r["scene_id"] for r in rows} == {"sos/procedural-3.glb"}
    scene = load_scene(str(glb))  # y-up, detected: the same geometry as the procedural scene
    assert np.abs(scene.vertices - procedural_scene(3).vertices).max() < 1e-6
    # import resolves sos/procedural-3.glb below the folder that holds sos/
    (tmp_path / "root").mkdir()
    (tmp_path / "root" / "sos").symlink_to(tmp_path / "scenes", target_is_directory=True)
    back = import_habitat(
        tmp_path / "hab/test/test.json.gz", tmp_path / "root", tmp_path / "back.parquet"
    )
    assert back.episodes_written == 2
    original, _ = read_episodes(episodes_file)
    imported, meta = read_episodes(tmp_path / "back.parquet")
    assert list(meta.scenes) == ["procedural-3"]
    for a, b in zip(original, imported, strict=True):
        assert np.abs(a.start_position - b.start_position).max() <= 1e-6
        assert abs(a.inspection_path_length - b.inspection_path_length) < 0.05


# ------------------------------------------------------------------------------------------ CLI


def test_cli_export_and_import(work, tmp_path):
    runner = CliRunner()
    result = runner.invoke(
        export_command, ["--format", "habitat", str(work["episodes"]), str(tmp_path / "hab")]
    )
    assert result.exit_code == 0, result.output
    assert "wrote 4 episodes" in result.output
    assert (tmp_path / "hab" / "val" / "content" / "apartment.json.gz").is_file()
    out = tmp_path / "back.parquet"
    result = runner.invoke(
        import_command,
        [
            "--format",
            "habitat",
            str(tmp_path / "hab" / "val" / "val.json.gz"),
            "--scenes-dir",
            str(work["scenes"]),
            "--out",
            str(out),
            "--seed",
            "1",
            "--report",
            str(tmp_path / "report.json"),
        ],
    )
    assert result.exit_code == 0, result.output
    assert f"wrote {out}: 4 of 4 episodes" in result.output
    assert json.loads((tmp_path / "report.json").read_text())["episodes_written"] == 4
    assert len(read_episodes(out)[0]) == 4


def test_cli_exports_an_episode_folder_like_the_file(work, tmp_path):
    from sos_bench.episodes.io import episodes_sha256

    folder = tmp_path / "episodes"  # the same episodes as work["episodes"], as a folder
    jobs = scene_jobs([str(work["glb"])], 4, seed=5, split="val", params=SamplingParameters())
    generate_episode_set(jobs, folder, workers=1, progress=False)
    assert folder.is_dir()
    result = CliRunner().invoke(
        export_command, [str(folder), str(tmp_path / "hab"), "--scenes-dir", str(work["scenes"])]
    )
    assert result.exit_code == 0, result.output
    assert "wrote 4 episodes" in result.output
    content = "val/content/apartment.json.gz"
    assert read_json_gz(tmp_path / "hab" / content) == read_json_gz(work["out"] / content)
    stub = read_json_gz(tmp_path / "hab" / "val" / "val.json.gz")
    assert stub["sos_bench"]["episodes_sha256"] == episodes_sha256(folder)
    assert stub["sos_bench"]["exported_from"] == "episodes"  # its name, not this machine's path


def test_cli_lists_dropped_episodes_and_fails_in_one_line(work, tmp_path):
    path, scenes_dir = _foreign_dataset(work, tmp_path)
    runner = CliRunner()
    result = runner.invoke(
        import_command,
        [
            str(path),
            "--scenes-dir",
            str(scenes_dir),
            "--out",
            str(tmp_path / "x.parquet"),
            "--target-height",
            "1.0",
        ],
    )
    assert result.exit_code == 0, result.output
    assert "start_not_navigable 1: apartment:3" in result.output
    assert "start_snapped 1: apartment:4" in result.output
    result = runner.invoke(
        import_command,
        [
            str(tmp_path / "missing.json.gz"),
            "--scenes-dir",
            str(scenes_dir),
            "--out",
            str(tmp_path / "y.parquet"),
        ],
    )
    assert result.exit_code == 2
    assert result.output.strip().count("\n") == 0 and result.output.startswith("error: ")
    result = runner.invoke(
        export_command, ["--format", "gibson", str(work["episodes"]), str(tmp_path / "z")]
    )
    assert result.exit_code == 2 and "gibson" in result.output
    for command in (export_command, import_command):
        result = runner.invoke(command, ["--help"])
        assert result.exit_code == 0 and "habitat" in result.output


def test_surface_targets_round_trip_with_their_normal(work, tmp_path):
    episodes_file = work["root"] / "surface.parquet"  # beside the scene's folder, as work's
    jobs = scene_jobs(
        [str(work["glb"])], 3, seed=8, split="val", params=SamplingParameters(target_kind="surface")
    )
    generate_episode_set(jobs, episodes_file, workers=1, progress=False)
    export_habitat(episodes_file, tmp_path / "hab")
    rows = read_json_gz(tmp_path / "hab/val/content/apartment.json.gz")["episodes"]
    original, _ = read_episodes(episodes_file)
    for row, e in zip(rows, original, strict=True):
        assert row["info"]["target_kind"] == "surface"
        assert np.allclose(habitat_to_z_up(row["info"]["target_normal"]), e.target_normal)
        # the PointNav goal is the approach point in front of the face, not T's floor position
        goal = habitat_to_z_up(row["goals"][0]["position"])[:2]
        assert np.allclose(goal, e.navigation_path[-1])
        assert not np.allclose(goal, e.target_position[:2])
    back = tmp_path / "back.parquet"
    report = import_habitat(tmp_path / "hab/val/val.json.gz", work["scenes"], back)
    assert report.episodes_written == 3 and not any(report.dropped.values())
    imported, _ = read_episodes(back)
    for a, b in zip(original, imported, strict=True):
        assert b.target_kind == "surface" and np.allclose(a.target_normal, b.target_normal)
        assert np.abs(a.target_position - b.target_position).max() <= 1e-6
        for name in (
            "inspection_path_length",
            "navigation_path_length",
            "euclidean_distance",
            "navigation_visible_length",
        ):
            assert abs(getattr(a, name) - getattr(b, name)) <= 1e-6, name
        assert a.visible_cell_count == b.visible_cell_count
    # a row whose info names an unknown kind is refused, naming the episode and the field
    bad = read_json_gz(tmp_path / "hab/val/content/apartment.json.gz")
    bad["episodes"][0]["info"]["target_kind"] = "plane"
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad/val.json.gz").write_bytes(gzip.compress(json.dumps(bad).encode()))
    from sos_bench.interop.habitat import HabitatFormatError

    with pytest.raises(HabitatFormatError, match=r"target_kind.*plane"):
        import_habitat(tmp_path / "bad/val.json.gz", work["scenes"], tmp_path / "bad.parquet")
