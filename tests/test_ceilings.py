"""Ceilings added by the loader: the ``ceiling: auto | none | HEIGHT`` option of load_scene."""

import numpy as np
import pytest
import trimesh
from PIL import Image
from shared_scenes import SCENES

from sos_bench.camera import DepthCamera
from sos_bench.errors import SceneError
from sos_bench.grid import compute_grid
from sos_bench.scenes import load_scene
from sos_bench.scenes.analytic import box_mesh, combine, empty_room
from sos_bench.scenes.ceilings import (
    AUTO_MIN_COVER,
    CeilingOption,
    ceiling_cover,
    ceiling_digest,
    map_ceiling_height,
    parse_ceiling,
)
from sos_bench.scenes.rosmaps import load_ros_map
from sos_bench.scenes.scene import files_digest
from sos_bench.spec import DEFAULT_SPEC, Spec


def small_map(tmp_path, name="m"):
    """A 4 x 3 m room (0.1 m cells) with a wall stub, walls all round."""
    img = np.full((30, 40), 254, np.uint8)
    img[0, :] = img[-1, :] = img[:, 0] = img[:, -1] = 0
    img[10:20, 20] = 0
    Image.fromarray(img).save(tmp_path / f"{name}.pgm")
    (tmp_path / f"{name}.yaml").write_text(
        f"image: {name}.pgm\nresolution: 0.1\norigin: [1.0, 2.0, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    return tmp_path / f"{name}.yaml"


def open_mesh(tmp_path, top=2.5):
    """The analytic empty room (floor and walls, no ceiling) as a .ply file."""
    room = empty_room()
    path = tmp_path / "open.ply"
    trimesh.Trimesh(room.vertices * [1, 1, top / 2.5], room.faces, process=False).export(path)
    return path


def down_quads(scene):
    tri = scene.triangles
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return n[:, 2] < 0


def test_parse_ceiling():
    assert parse_ceiling("auto") == CeilingOption("auto")
    assert parse_ceiling(None) == CeilingOption("auto")
    assert parse_ceiling(" None ") == CeilingOption("none")
    assert parse_ceiling("2.51") == CeilingOption("height", 2.51)
    assert parse_ceiling(3) == CeilingOption("height", 3.0)
    assert parse_ceiling("3.0004").height == 3.0 and parse_ceiling("2.51").text == "2.51"
    for bad in ("high", "-1", "0", "nan", "inf"):
        with pytest.raises(SceneError, match="ceiling"):
            parse_ceiling(bad)


def test_ros_map_gets_a_ceiling_by_default(tmp_path):
    path = small_map(tmp_path)
    as_is = load_ros_map(path)
    scene = load_scene(str(path))
    assert map_ceiling_height(DEFAULT_SPEC) == 2.51
    assert scene.ceiling == 2.51
    n = len(as_is.faces)
    np.testing.assert_array_equal(scene.vertices[: len(as_is.vertices)], as_is.vertices)
    np.testing.assert_array_equal(scene.faces[:n], as_is.faces)
    assert len(scene.faces) == n + 2
    assert down_quads(scene)[n:].all()
    new = scene.vertices[len(as_is.vertices) :]
    assert np.allclose(new[:, 2], 2.51)
    np.testing.assert_allclose(new[:, :2].min(0), as_is.bounds[0, :2])
    np.testing.assert_allclose(new[:, :2].max(0), as_is.bounds[1, :2])
    # identity: the files' digest with the ceiling folded in; 'none' is the map as it was
    files = files_digest([path, tmp_path / "m.pgm"])
    assert scene.source_sha256 == files == as_is.sha256
    assert scene.sha256 == ceiling_digest(files, 2.51) != files
    none = load_scene(str(path), ceiling="none")
    assert none.sha256 == files and none.ceiling is None
    np.testing.assert_array_equal(none.vertices, as_is.vertices)
    # an explicit height is another scene; the same height as auto is the same scene
    high = load_scene(str(path), ceiling="3.2")
    assert high.ceiling == 3.2 and high.sha256 not in (scene.sha256, files)
    assert load_scene(str(path), ceiling=2.51).sha256 == scene.sha256
    # the map's wall height moves the automatic ceiling with it
    spec = Spec(map_wall_height=3.0)
    assert load_scene(str(path), spec=spec).ceiling == 3.01


def test_ceiling_changes_neither_grid_nor_line_of_sight(tmp_path):
    path = small_map(tmp_path)
    with_c, without = load_scene(str(path)), load_scene(str(path), ceiling="none")
    a, b = compute_grid(with_c), compute_grid(without)
    np.testing.assert_array_equal(a.free, b.free)
    np.testing.assert_array_equal(a.occupied, b.occupied)
    np.testing.assert_array_equal(a.origin, b.origin)
    # the camera: the upper half no longer sees past the walls' tops
    poses = np.array([[2.0, 3.5, 0.0], [4.0, 3.5, np.pi / 2]])
    up_with = DepthCamera(with_c, width=32, height=32).render(poses)[:, :16]
    up_without = DepthCamera(without, width=32, height=32).render(poses)[:, :16]
    assert (up_without >= DEFAULT_SPEC.max_depth).any()
    assert (up_with < DEFAULT_SPEC.max_depth).all()


def test_ceiling_below_agent_height_is_refused(tmp_path):
    with pytest.raises(SceneError, match="agent_height"):
        load_scene(str(small_map(tmp_path)), ceiling="1.2")


def test_procedural_scenes_are_left_as_they_are():
    for source in ("procedural:0", "procedural:3000"):
        scene = load_scene(source)
        none = load_scene(source, ceiling="none")
        assert scene.ceiling is None and scene.sha256 == none.sha256 == scene.mesh_sha256()
        np.testing.assert_array_equal(scene.faces, none.faces)
        # the rule itself finds them covered
        assert ceiling_cover(scene, DEFAULT_SPEC)[0] == 1.0


def test_mesh_without_ceiling_gets_one_above_its_top(tmp_path):
    path = open_mesh(tmp_path, top=2.8)
    raw = load_scene(str(path), ceiling="none")
    cover, points = ceiling_cover(raw, DEFAULT_SPEC)
    assert cover == 0.0 and points > 100
    scene = load_scene(str(path))
    assert scene.ceiling == pytest.approx(2.81, abs=1e-9)
    assert scene.sha256 == ceiling_digest(files_digest([path]), 2.81)
    assert ceiling_cover(scene, DEFAULT_SPEC)[0] == 1.0


def test_mesh_with_a_ceiling_is_left_alone(tmp_path):
    room = empty_room()
    v, f = combine([(room.vertices, room.faces), box_mesh((-0.1, -0.1, 2.5), (4.1, 3.1, 2.6))])
    path = tmp_path / "closed.ply"
    trimesh.Trimesh(v, f, process=False).export(path)
    scene = load_scene(str(path))
    assert ceiling_cover(scene, DEFAULT_SPEC)[0] == 1.0
    assert scene.ceiling is None and scene.sha256 == files_digest([path])


def test_mesh_half_covered_follows_the_threshold(tmp_path):
    # a lid over part of the room: the share of covered open floor decides
    room = empty_room(width=4.0)
    for lid_to, added in ((1.2, True), (3.0, False)):
        v, f = combine(
            [(room.vertices, room.faces), box_mesh((-0.1, -0.1, 2.5), (lid_to, 3.1, 2.6))]
        )
        path = tmp_path / f"lid{lid_to}.ply"
        trimesh.Trimesh(v, f, process=False).export(path)
        raw = load_scene(str(path), ceiling="none")
        assert (ceiling_cover(raw, DEFAULT_SPEC)[0] < AUTO_MIN_COVER) == added
        assert (load_scene(str(path)).ceiling is not None) == added


@pytest.mark.parametrize(
    "rel, expected",
    [
        ("aws_small_house_3d/small_house_collision.glb", 3.01),
        ("aws_bookstore_3d/bookstore_collision.glb", 3.438),
        ("aws_hospital_3d/hospital_floor1_collision.glb", None),  # has its own ceiling
        ("aws_hospital_3d/hospital_floor1_walls_floor_only.glb", 3.01),
        ("intel_research_lab/intel.yaml", 2.51),
    ],
)
def test_real_buildings(rel, expected):
    path = SCENES / rel
    assert path.exists(), f"{path} is missing: these tests need ../shared/scenes"
    scene = load_scene(str(path))
    if expected is None:
        assert scene.ceiling is None and scene.sha256 == scene.source_sha256
    else:
        assert scene.ceiling == pytest.approx(expected, abs=1e-9)
        assert scene.source_sha256 == load_scene(str(path), ceiling="none").sha256
