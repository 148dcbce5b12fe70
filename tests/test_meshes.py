"""Mesh loading: shared real scenes, up-axis and floor detection, units, bad input."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import trimesh
from shared_scenes import SCENES

from sos_bench.errors import SceneError
from sos_bench.scenes import load_scene
from sos_bench.scenes.meshes import (
    detect_floor_height,
    detect_up_axis,
    load_mesh,
    y_up_to_z_up,
)
from sos_bench.scenes.scene import files_digest

# file -> (floor height, tolerance, approximate x/y extent in metres)
SHARED_MESHES = {
    # the floor slab spans z = -0.277 .. +0.013: the walkable top is +0.013; the README's
    # "floor at z=-0.28" is the slab's underside (a downward face), not a floor
    "aws_bookstore_3d/bookstore_collision.glb": (0.013, 0.005, (15.7, 14.6)),
    "aws_small_house_3d/small_house_collision.glb": (0.0, 0.02, (19.0, 11.4)),
    "aws_hospital_3d/hospital_floor1_collision.glb": (0.0, 0.02, (25.1, 57.0)),
    "aws_hospital_3d/hospital_floor1_walls_floor_only.glb": (0.0, 0.02, (25.1, 56.1)),
    "habitat_simple_room/simple_room.glb": (0.145, 0.005, (10.5, 10.85)),
}
PLY = "habitat_simple_room/receptacle_mesh_simple_room_table.ply"


def scenes_dir() -> Path:
    if not SCENES.is_dir():
        pytest.fail(
            f"the shared scenes folder {SCENES} is missing; these tests need the "
            "real scenes in ../shared/scenes next to the repository, or set "
            "SOS_BENCH_SCENES_DIR"
        )
    return SCENES


def source_sha256(folder: Path, name: str) -> str:
    """The sha256 that the folder's SOURCE.txt records for a file."""
    text = (folder / "SOURCE.txt").read_text()
    m = re.search(
        rf"(?:local_file|repo_path): (?:\S*/)?{re.escape(name)}\s*\n(?:.*\n)*?"
        r"\s*sha256: ([0-9a-f]{64})",
        text,
    )
    assert m, f"no sha256 for {name} in {folder / 'SOURCE.txt'}"
    return m.group(1)


def raw_triangles(path: Path):
    """Vertices and faces of a file with trimesh, node transforms applied, no conversion."""
    mesh = trimesh.load(str(path), force="scene", process=False).to_geometry()
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces)


def quad(corners, *, reverse=False):
    """Two triangles of the quad with the given 4 corners (counter-clockwise = normal by RHR)."""
    v = np.asarray(corners, dtype=np.float64)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    return v, (f[:, ::-1] if reverse else f)


def horizontal_quad(x0, y0, x1, y1, z, *, down=False):
    return quad([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], reverse=down)


def combine(*parts):
    verts, faces, n = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + n)
        n += len(v)
    return np.concatenate(verts), np.concatenate(faces)


def room(floor_z=0.0):
    """A z-up test room: 6 x 4 m floor, a 1 x 1 m table at 0.8 m, four 3 m walls (inward)."""
    parts = [
        horizontal_quad(0, 0, 6, 4, floor_z),
        horizontal_quad(2, 1, 3, 2, floor_z + 0.8),
        horizontal_quad(0, 0, 6, 4, floor_z + 3.0, down=True),
    ]
    z0, z1 = floor_z, floor_z + 3.0
    parts.append(quad([[0, 0, z0], [6, 0, z0], [6, 0, z1], [0, 0, z1]], reverse=True))
    parts.append(quad([[6, 0, z0], [6, 4, z0], [6, 4, z1], [6, 0, z1]], reverse=True))
    parts.append(quad([[6, 4, z0], [0, 4, z0], [0, 4, z1], [6, 4, z1]], reverse=True))
    parts.append(quad([[0, 4, z0], [0, 0, z0], [0, 0, z1], [0, 4, z1]], reverse=True))
    return combine(*parts)


def write_mesh(path: Path, vertices, faces) -> Path:
    trimesh.Trimesh(vertices=vertices, faces=faces, process=False).export(str(path))
    return path


# --------------------------------------------------------------------------- shared scenes


def test_shared_scene_files_present():
    folder = scenes_dir()
    assert len(sorted(folder.glob("*/*.glb"))) == 5
    assert len(sorted(folder.glob("*/*.ply"))) == 1
    for rel in [*SHARED_MESHES, PLY]:
        assert (folder / rel).is_file(), rel


@pytest.mark.parametrize("rel", sorted(SHARED_MESHES))
def test_shared_mesh_loads(rel):
    path = scenes_dir() / rel
    floor, tol, (ex, ey) = SHARED_MESHES[rel]
    scene = load_mesh(path)
    vertices, faces = raw_triangles(path)
    # z-up inside the file (simple_room.glb too, although glTF's convention is y-up)
    assert detect_up_axis(vertices, faces) == "z"
    np.testing.assert_array_equal(scene.vertices, vertices)
    assert scene.vertices.dtype == np.float64 and scene.faces.dtype == np.int32
    assert scene.triangle_count == len(faces) > 0
    assert abs(scene.floor_height - floor) <= tol, scene.floor_height
    ext = np.ptp(scene.vertices, axis=0)
    assert ext[0] == pytest.approx(ex, abs=0.3) and ext[1] == pytest.approx(ey, abs=0.3)
    assert 2.0 < ext[2] < 7.0  # metres, one storey
    assert scene.kind == "mesh"
    assert scene.scene_id == path.stem
    assert scene.source == str(path)
    assert scene.source_files == (str(path),)
    assert scene.sha256 == files_digest([path]) == source_sha256(path.parent, path.name)
    # the load_scene dispatch gives the same scene with ceiling="none" (load_mesh's, as the
    # file is); its default (auto) only appends a ceiling quad, tests/test_ceilings.py
    again = load_scene(str(path), ceiling="none")
    np.testing.assert_array_equal(again.vertices, scene.vertices)
    assert again.floor_height == scene.floor_height and again.sha256 == scene.sha256
    default = load_scene(str(path))
    np.testing.assert_array_equal(default.vertices[: len(scene.vertices)], scene.vertices)
    assert default.source_sha256 == scene.sha256


def test_hospital_walls_below_floor_are_not_floors():
    path = scenes_dir() / "aws_hospital_3d/hospital_floor1_collision.glb"
    scene = load_mesh(path)
    assert scene.bounds[0, 2] == pytest.approx(-3.0, abs=0.01)  # wall bottoms face down
    assert abs(scene.floor_height) < 0.02


def test_shared_ply_is_y_up_and_lies_on_the_table():
    """The receptacle .ply is exported y-up by Blender: a horizontal quad along file y.

    Detection says 'y'; converted, it lies 1.5 cm over the table top of simple_room.glb."""
    folder = scenes_dir()
    path = folder / PLY
    vertices, faces = raw_triangles(path)
    assert detect_up_axis(vertices, faces) == "y"
    scene = load_mesh(path)
    np.testing.assert_allclose(scene.vertices, y_up_to_z_up(vertices))
    np.testing.assert_array_equal(load_mesh(path, up="y").vertices, scene.vertices)
    assert scene.triangle_count == 2
    assert scene.floor_height == pytest.approx(1.1675, abs=1e-4)
    lo, hi = scene.bounds
    np.testing.assert_allclose(lo[:2], [-0.45, -0.45], atol=1e-5)
    np.testing.assert_allclose(hi[:2], [0.95, 0.95], atol=1e-5)
    table = load_mesh(folder / "habitat_simple_room/simple_room.glb")
    tv = table.vertices
    top = tv[(tv[:, 0] >= -0.46) & (tv[:, 0] <= 0.96) & (tv[:, 1] >= -0.46) & (tv[:, 1] <= 0.96)]
    assert scene.floor_height - top[:, 2].max() == pytest.approx(0.0155, abs=0.002)
    # forced z-up it is a vertical quad: no floor, and the message says so
    with pytest.raises(SceneError, match=r"no floor found.*try --up y") as err:
        load_mesh(path, up="z")
    assert path.name in str(err.value)


# --------------------------------------------------------------------------- up axis


def test_y_up_glb_round_trip(tmp_path):
    """A z-up mesh rotated to y-up and exported as .glb loads back as the original."""
    src = scenes_dir() / "aws_small_house_3d/small_house_collision.glb"
    original = load_mesh(src)
    v = original.vertices
    y_up = np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1)  # inverse of (x, y, z) -> (x, -z, y)
    path = write_mesh(tmp_path / "house_yup.glb", y_up, original.faces)
    assert detect_up_axis(*raw_triangles(path)) == "y"
    loaded = load_mesh(path)
    np.testing.assert_allclose(loaded.vertices, original.vertices, atol=1e-6)
    np.testing.assert_array_equal(loaded.faces, original.faces)
    assert loaded.floor_height == pytest.approx(original.floor_height, abs=1e-6)
    # control: the same mesh exported z-up is detected z-up
    zpath = write_mesh(tmp_path / "house_zup.glb", v, original.faces)
    np.testing.assert_allclose(load_mesh(zpath).vertices, v, atol=1e-6)


def test_y_up_conversion_is_a_proper_rotation():
    v = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_array_equal(y_up_to_z_up(v), [[1.0, -3.0, 2.0]])
    # winding is kept: an upward (+y) face of a y-up file faces +z after conversion
    tri = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # normal +y
    n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
    assert n[1] > 0
    t = y_up_to_z_up(tri)
    assert np.cross(t[1] - t[0], t[2] - t[0])[2] > 0


def test_detect_up_axis_synthetic_room():
    v, f = room()
    assert detect_up_axis(v, f) == "z"
    y_up = np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1)
    assert detect_up_axis(y_up, f) == "y"


def test_explicit_up_overrides_detection(tmp_path):
    v, f = room()
    path = write_mesh(tmp_path / "room.ply", v, f)
    scene = load_mesh(path, up="Z")
    np.testing.assert_allclose(scene.vertices, v)
    forced = load_mesh(path, up="y", floor_height=0.0)
    np.testing.assert_allclose(forced.vertices, y_up_to_z_up(v))


@pytest.mark.parametrize("bad, suggestion", [("zz", "'z'"), ("yy", "'y'"), ("x", "'y'")])
def test_invalid_up_axis(tmp_path, bad, suggestion):
    v, f = room()
    path = write_mesh(tmp_path / "room.glb", v, f)
    with pytest.raises(SceneError, match=r"(?i)did you mean") as err:
        load_mesh(path, up=bad)
    assert suggestion in str(err.value)
    assert "room.glb" in str(err.value)


# --------------------------------------------------------------------------- floor height


def test_floor_height_of_room():
    for z in (0.0, 0.3, -0.28, 1.7):
        v, f = room(z)
        assert detect_floor_height(v, f) == pytest.approx(z, abs=1e-9)


def test_floor_is_lowest_large_surface():
    big_low = horizontal_quad(0, 0, 10, 10, 0.0)  # 100 m^2 at 0
    bigger_high = horizontal_quad(0, 0, 10, 15, 3.0)  # 150 m^2 at 3
    tiny_below = horizontal_quad(0, 0, 0.7, 0.7, -1.0)  # 0.49 m^2 < 1 m^2
    small_below = horizontal_quad(0, 0, 5, 5, -2.0)  # 25 m^2 < 0.2 * 150
    assert detect_floor_height(*combine(big_low, bigger_high)) == pytest.approx(0.0)
    assert detect_floor_height(*combine(big_low, bigger_high, tiny_below)) == pytest.approx(0.0)
    assert detect_floor_height(*combine(big_low, bigger_high, small_below)) == pytest.approx(0.0)
    # 40 m^2 >= 0.2 * 150: large enough to be the floor
    large_below = horizontal_quad(0, 0, 5, 8, -2.0)
    assert detect_floor_height(*combine(big_low, bigger_high, large_below)) == pytest.approx(-2)


def test_floor_ignores_downward_faces_and_merges_bin_edges():
    floor_a = horizontal_quad(0, 0, 10, 5, 0.049)
    floor_b = horizontal_quad(0, 5, 10, 10, 0.051)  # same floor, other side of a bin edge
    wall_bottom = horizontal_quad(0, 0, 10, 10, -3.0, down=True)
    h = detect_floor_height(*combine(floor_a, floor_b, wall_bottom))
    assert h == pytest.approx(0.05, abs=1e-9)


def test_floor_detection_respects_slope():
    # a 60 degree slope is not floor; a 30 degree one is (a 0.1 m wide strip, 100 m long)
    rise = 0.1 * np.tan(np.radians(60))
    steep = quad([[0, 0, 0], [100, 0, 0], [100, 0.1, rise], [0, 0.1, rise]])
    with pytest.raises(ValueError):
        detect_floor_height(*steep)
    rise = 0.1 * np.tan(np.radians(30))
    gentle = quad([[0, 0, 0], [100, 0, 0], [100, 0.1, rise], [0, 0.1, rise]])
    assert detect_floor_height(*gentle) == pytest.approx(rise / 2, abs=1e-9)


def test_floor_height_override(tmp_path):
    v, f = room(0.3)
    path = write_mesh(tmp_path / "room.obj", v, f)
    assert load_mesh(path).floor_height == pytest.approx(0.3)
    assert load_mesh(path, floor_height=1.0).floor_height == 1.0


# --------------------------------------------------------------------------- formats


def test_gltf_with_external_buffers(tmp_path):
    v, f = room()
    files = trimesh.exchange.gltf.export_gltf(
        trimesh.Scene(trimesh.Trimesh(vertices=v, faces=f, process=False))
    )
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    gltf = tmp_path / "model.gltf"
    bins = sorted(p for p in tmp_path.glob("*.bin"))
    assert bins
    scene = load_mesh(gltf)
    np.testing.assert_allclose(scene.vertices, v, atol=1e-6)
    assert scene.source_files[0] == str(gltf)
    assert sorted(scene.source_files[1:]) == sorted(str(b) for b in bins)
    assert scene.sha256 == files_digest([Path(p) for p in scene.source_files])
    assert scene.sha256 != files_digest([gltf])
    bins[0].unlink()
    with pytest.raises(SceneError, match=r"model\.gltf"):
        load_mesh(gltf)


def test_multi_node_scene_applies_transforms(tmp_path):
    v, f = room()
    s = trimesh.Scene()
    s.add_geometry(
        trimesh.Trimesh(v, f, process=False),
        node_name="a",
        transform=trimesh.transformations.translation_matrix([10, 0, 0]),
    )
    s.add_geometry(
        trimesh.Trimesh(v, f, process=False),
        node_name="b",
        transform=trimesh.transformations.rotation_matrix(np.pi / 2, [0, 0, 1]),
    )
    path = tmp_path / "two.glb"
    s.export(str(path))
    scene = load_mesh(path)
    assert scene.triangle_count == 2 * len(f)
    lo, hi = scene.bounds
    np.testing.assert_allclose(lo, [-4, 0, 0], atol=1e-6)
    np.testing.assert_allclose(hi, [16, 6, 3], atol=1e-6)


# --------------------------------------------------------------------------- bad input


def check_error(path, match, **kw):
    with pytest.raises(SceneError, match=match) as err:
        load_mesh(path, **kw)
    assert Path(path).name in str(err.value)
    return str(err.value)


def test_missing_file(tmp_path):
    check_error(tmp_path / "nowhere.glb", "not found")
    with pytest.raises(SceneError, match=r"nowhere\.glb"):
        load_scene(str(tmp_path / "nowhere.glb"))


def test_truncated_glb(tmp_path):
    v, f = room()
    good = write_mesh(tmp_path / "good.glb", v, f)
    data = good.read_bytes()
    for cut in (len(data) // 2, 100, 10):
        bad = tmp_path / f"cut{cut}.glb"
        bad.write_bytes(data[:cut])
        check_error(bad, "cannot read")


def test_garbage_ply(tmp_path):
    bad = tmp_path / "garbage.ply"
    bad.write_bytes(b"this is not a ply file \x00\x01\x02\xff" * 10)
    check_error(bad, "cannot read")
    half = tmp_path / "halfheader.ply"
    half.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1 2\n")
    check_error(half, "cannot read")


def test_empty_mesh(tmp_path):
    empty = tmp_path / "empty.obj"
    empty.write_text("")
    check_error(empty, "no triangles")
    points = tmp_path / "points.obj"
    points.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\n")
    check_error(points, "no triangles")


def test_all_ceiling(tmp_path):
    v, f = horizontal_quad(0, 0, 5, 5, 2.5, down=True)
    path = tmp_path / "ceiling.ply"
    path.write_text(
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n"
        "property float y\nproperty float z\nelement face 2\n"
        "property list uchar int vertex_indices\nend_header\n"
        + "".join(f"{a} {b} {c}\n" for a, b, c in v)
        + "".join(f"3 {a} {b} {c}\n" for a, b, c in f)
    )
    msg = check_error(path, "no floor found")
    assert "up axis wrong" in msg and "--up" in msg
    # with an explicit floor height there is nothing to detect
    assert load_mesh(path, floor_height=0.0).triangle_count == 2


def test_tiny_floor_is_no_floor(tmp_path):
    v, f = horizontal_quad(0, 0, 0.5, 0.5, 0.0)
    check_error(write_mesh(tmp_path / "tiny.ply", v, f), "no floor found")


def test_centimetres(tmp_path):
    v, f = room()
    path = write_mesh(tmp_path / "room_cm.glb", v * 100.0, f)
    msg = check_error(path, "looks like centimetres")
    assert "scale by 0.01" in msg
    # a y-up file in centimetres is caught after the up conversion
    y_up = np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1) * 100
    check_error(write_mesh(tmp_path / "room_cm_yup.glb", y_up, f), "looks like centimetres")
    # a huge extent in any direction
    far = np.concatenate([v, [[5000.0, 0.0, 0.0]]])
    check_error(write_mesh(tmp_path / "far.ply", far, f), "looks like centimetres")
    # the same room in metres, and a 200 m plan one storey high, are fine
    assert load_mesh(write_mesh(tmp_path / "room_m.glb", v, f)).floor_height == 0.0
    wide = v * np.array([50.0, 50.0, 1.0])
    assert load_mesh(write_mesh(tmp_path / "wide.glb", wide, f)).floor_height == 0.0


def test_non_numeric_floor_height(tmp_path):
    v, f = room()
    check_error(write_mesh(tmp_path / "room.glb", v, f), "not a number", floor_height="low")


def _write_basis_glb(path: Path, vertices_zup: np.ndarray, faces: np.ndarray) -> None:
    """A y-up .glb like HM3D's *.basis.glb: geometry plus a KHR_texture_basisu (KTX2) texture
    that nothing here can decode, the extension marked as required."""
    import json
    import struct

    v = np.asarray(vertices_zup, np.float32)
    v_yup = np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1).astype(np.float32)
    uv = np.zeros((len(v), 2), np.float32)
    idx = np.asarray(faces, np.uint32).ravel()
    ktx2 = b"\xabKTX 20\xbb\r\n\x1a\n" + b"\x00" * 64  # a KTX2 header and no image data
    views, binary = [], b""
    for blob in (v_yup.tobytes(), uv.tobytes(), idx.tobytes(), ktx2):
        views.append({"buffer": 0, "byteOffset": len(binary), "byteLength": len(blob)})
        binary += blob + b"\x00" * ((-len(blob)) % 4)
    doc = {
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_texture_basisu"],
        "extensionsRequired": ["KHR_texture_basisu"],
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [
            {
                "primitives": [
                    {"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}
                ]
            }
        ],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
        "textures": [{"extensions": {"KHR_texture_basisu": {"source": 0}}}],
        "images": [{"bufferView": 3, "mimeType": "image/ktx2"}],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": len(v),
                "type": "VEC3",
                "min": v_yup.min(0).tolist(),
                "max": v_yup.max(0).tolist(),
            },
            {"bufferView": 1, "componentType": 5126, "count": len(v), "type": "VEC2"},
            {"bufferView": 2, "componentType": 5125, "count": len(idx), "type": "SCALAR"},
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": len(binary)}],
    }
    js = json.dumps(doc).encode()
    js += b" " * ((-len(js)) % 4)
    path.write_bytes(
        struct.pack("<III", 0x46546C67, 2, 28 + len(js) + len(binary))
        + struct.pack("<II", len(js), 0x4E4F534A)
        + js
        + struct.pack("<II", len(binary), 0x004E4942)
        + binary
    )


def test_hm3d_style_basis_textured_glb_loads_its_geometry(tmp_path):
    from sos_bench.scenes.analytic import table_and_shelf_room

    room = table_and_shelf_room()
    path = tmp_path / "00800-TEEsavR23oF.basis.glb"
    _write_basis_glb(path, room.vertices, room.faces)
    scene = load_scene(str(path), ceiling="none")  # up axis detected (y-up file)
    np.testing.assert_allclose(scene.vertices, room.vertices.astype(np.float32), atol=1e-6)
    np.testing.assert_array_equal(scene.faces, room.faces)
    assert scene.floor_height == pytest.approx(0.0, abs=1e-6)
