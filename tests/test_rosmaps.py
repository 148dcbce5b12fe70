"""ROS map_server maps: classification, wall mesh, origin/yaw, shared real maps, bad input."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from shared_scenes import SCENES

from sos_bench.errors import SceneError
from sos_bench.scenes import load_scene
from sos_bench.scenes.rosmaps import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    load_ros_map,
    map_mesh,
    plain_pgm_pixels,
    read_ros_map,
)
from sos_bench.scenes.scene import files_digest
from sos_bench.spec import Spec

SHARED_MAPS = [
    "aces_ut_austin/aces.yaml",
    "aws_bookstore/map.yaml",
    "aws_hospital_3d/hospital_floor1_derived.yaml",
    "aws_small_house/map.yaml",
    "intel_research_lab/intel.yaml",
    "mit_building_31/building_31.yaml",
    "mit_csail/csail.yaml",
    "mit_stata_basement/stata_basement.yaml",
    "nav2_depot/depot.yaml",
    "nav2_warehouse/warehouse.yaml",
    "upenn_levine_lobby/levinelobby.yaml",
    "willow_garage_2010/willow-2010-02-18-0.10.yaml",
    "willow_garage_full_5cm/willow-full-0.05.yaml",
]

F, X, U = FREE, OCCUPIED, UNKNOWN  # X: occupied (the letter O would read as a zero)
H = 2.5  # default map wall height


def scenes_dir() -> Path:
    if not SCENES.is_dir():
        pytest.fail(
            f"the shared scenes folder {SCENES} is missing; these tests need the "
            "real maps in ../shared/scenes next to the repository, or set "
            "SOS_BENCH_SCENES_DIR"
        )
    return SCENES


def write_map(
    folder: Path,
    pixels,
    *,
    name="m",
    ext="pgm",
    yaml_extra="",
    resolution=0.1,
    origin=(0.0, 0.0, 0.0),
    negate=0,
    occ=0.65,
    free=0.196,
    mode=None,
    image_name=None,
) -> Path:
    """Write an image (uint8 [H, W] grey or [H, W, C] colour) and its YAML; return the YAML."""
    pixels = np.asarray(pixels, dtype=np.uint8)
    image = folder / (image_name or f"{name}.{ext}")
    Image.fromarray(pixels).save(image)
    lines = [
        f"image: {image.name}",
        f"resolution: {resolution}",
        f"origin: [{origin[0]}, {origin[1]}, {origin[2]}]",
        f"negate: {negate}",
        f"occupied_thresh: {occ}",
        f"free_thresh: {free}",
    ]
    if mode:
        lines.append(f"mode: {mode}")
    path = folder / f"{name}.yaml"
    path.write_text("\n".join(lines) + "\n" + yaml_extra)
    return path


def ray_hits(vertices, faces, origins, directions):
    """Ray/triangle hits (Moller-Trumbore, both sides): t [R, M] (inf: none), normals [M, 3]."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    o = np.atleast_2d(np.asarray(origins, dtype=np.float64))[:, None, :]
    d = np.atleast_2d(np.asarray(directions, dtype=np.float64))[:, None, :]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    p = np.cross(d, e2)
    det = np.einsum("rmk,mk->rm", p, e1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = o - tri[:, 0]
        u = np.einsum("rmk,rmk->rm", s, p) * inv
        q = np.cross(s, e1)
        v = np.einsum("rmk,rmk->rm", d, q) * inv
        t = np.einsum("mk,rmk->rm", e2, q) * inv
        ok = (np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    normals = np.cross(e1, e2)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return np.where(ok, t, np.inf), normals


def down_hits(vertices, faces, xy, z0=10.0):
    """z of the first hit of a downward ray from (x, y, z0) per point (nan: no hit)."""
    xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
    origins = np.column_stack([xy, np.full(len(xy), z0)])
    t, _ = ray_hits(vertices, faces, origins, np.tile([0.0, 0.0, -1.0], (len(xy), 1)))
    first = t.min(axis=1)
    return np.where(np.isfinite(first), z0 - first, np.nan)


# --------------------------------------------------------------------------- classification

GREYS = [0, 89, 90, 100, 204, 205, 206, 230, 254, 255]


def test_trinary_thresholds(tmp_path):
    # p = (255 - v) / 255: 89 -> 0.651 occ, 90 -> 0.647 unknown, 205 -> 0.19608 unknown (> 0.196),
    # 206 -> 0.192 free
    m = read_ros_map(write_map(tmp_path, [GREYS]))
    assert m.state.tolist() == [[X, X, U, U, U, U, F, F, F, F]]
    assert m.state.dtype == np.int8
    assert m.mode == "trinary" and not m.negate


def test_negate(tmp_path):
    # p = v / 255: 0 free; 50 -> 0.19608 unknown; 49 -> 0.192 free; 166 -> 0.651 occ
    m = read_ros_map(write_map(tmp_path, [[0, 49, 50, 100, 165, 166, 205, 254]], negate=1))
    assert m.state.tolist() == [[F, F, U, U, U, X, X, X]]
    assert m.negate


def test_thresholds_from_yaml(tmp_path):
    # free_thresh 0.5: 150 (p 0.41) is free; occupied_thresh 0.9: 20 (p 0.92) occ, 40 (p 0.84) not
    m = read_ros_map(write_map(tmp_path, [[20, 40, 150, 120]], occ=0.9, free=0.5))
    assert m.state.tolist() == [[X, U, F, U]]
    assert m.occupied_thresh == 0.9 and m.free_thresh == 0.5
    # strict inequalities: p == free_thresh is not free, p == occupied_thresh is not occupied
    # (204 -> p = 51/255 = 0.2 exactly, 51 -> p = 0.8 exactly)
    e = read_ros_map(write_map(tmp_path, [[204, 205, 51, 50]], name="e", occ=0.8, free=0.2))
    assert e.state.tolist() == [[U, F, U, X]]


def test_defaults_when_keys_are_missing(tmp_path):
    Image.fromarray(np.array([GREYS], dtype=np.uint8)).save(tmp_path / "d.pgm")
    path = tmp_path / "d.yaml"
    path.write_text("image: d.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    m = read_ros_map(path)
    assert m.state.tolist() == [[X, X, U, U, U, U, F, F, F, F]]
    assert (m.occupied_thresh, m.free_thresh, m.negate, m.mode) == (0.65, 0.196, False, "trinary")


def test_scale_mode(tmp_path):
    rgba = np.zeros((1, 5, 4), dtype=np.uint8)
    rgba[0, :, :3] = np.array([0, 100, 254, 254, 0])[:, None]
    rgba[0, :, 3] = [255, 255, 255, 128, 0]
    # in-between probabilities are unknown; a not fully opaque pixel is unknown (as nav2)
    m = read_ros_map(write_map(tmp_path, rgba, ext="png", mode="scale"))
    assert m.state.tolist() == [[X, U, F, U, U]]
    assert m.mode == "scale"
    # trinary ignores alpha
    t = read_ros_map(write_map(tmp_path, rgba, name="t", ext="png", mode="trinary"))
    assert t.state.tolist() == [[X, U, F, F, X]]


def test_raw_mode(tmp_path):
    # raw: the value is the occupancy in percent; above 100 is unknown; negate is ignored
    v = [[0, 19, 20, 50, 65, 66, 100, 101, 255]]
    m = read_ros_map(write_map(tmp_path, v, mode="raw"))
    assert m.state.tolist() == [[F, F, U, U, U, X, X, U, U]]
    n = read_ros_map(write_map(tmp_path, v, name="n", mode="raw", negate=1))
    assert n.state.tolist() == m.state.tolist()


def test_rgb_png_averages_channels(tmp_path):
    # mean of R, G, B, not luminance: (0, 255, 0) -> 85 occ (luminance 150 would be unknown);
    # (255, 255, 0) -> 170 unknown (luminance 226 would be free)
    rgb = np.array(
        [[[0, 255, 0], [255, 255, 0], [10, 20, 30], [250, 254, 255], [200, 210, 205]]],
        dtype=np.uint8,
    )
    m = read_ros_map(write_map(tmp_path, rgb, ext="png"))
    assert m.state.tolist() == [[X, U, X, F, U]]


def test_grey_png_and_palette_png(tmp_path):
    m = read_ros_map(write_map(tmp_path, [GREYS], ext="png"))
    assert m.state.tolist() == [[X, X, U, U, U, U, F, F, F, F]]
    pal = Image.fromarray(np.array([[0, 205, 254]], dtype=np.uint8)).convert("P")
    pal.save(tmp_path / "p.png")
    (tmp_path / "p.yaml").write_text("image: p.png\nresolution: 0.1\norigin: [0, 0, 0]\n")
    assert read_ros_map(tmp_path / "p.yaml").state.tolist() == [[X, U, F]]


def test_unknown_is_never_free(tmp_path):
    pixels = np.full((6, 6), 205, dtype=np.uint8)
    pixels[2, 3] = 254
    path = write_map(tmp_path, pixels)
    m = read_ros_map(path)
    assert (m.state == F).sum() == 1 and (m.state == U).sum() == 35
    scene = load_ros_map(path)
    xy = m.pixel_centers(*np.nonzero(np.ones((6, 6), bool)))
    z = down_hits(scene.vertices, scene.faces, xy).reshape(6, 6)
    expected = np.full((6, 6), H)
    expected[2, 3] = 0.0
    np.testing.assert_allclose(z, expected, atol=1e-9)


# --------------------------------------------------------------------------- wall mesh

PATTERN = np.array(
    [
        [254, 254, 254, 254, 254, 254, 254],
        [254, 0, 0, 0, 254, 205, 254],
        [254, 0, 0, 0, 254, 205, 205],
        [254, 254, 254, 0, 254, 254, 254],
        [0, 254, 254, 254, 254, 0, 254],
    ],
    dtype=np.uint8,
)


def test_walls_exactly_over_occupied_and_unknown_cells(tmp_path):
    res = 0.1
    path = write_map(tmp_path, PATTERN, resolution=res, origin=(-1.0, 2.0, 0.0))
    m = read_ros_map(path)
    scene = load_ros_map(path)
    assert scene.floor_height == 0.0
    h, w = PATTERN.shape
    solid = m.state != F
    # sample a 5 x 5 lattice inside every cell (away from the cell edges)
    offsets = np.array([0.1, 0.3, 0.5, 0.7, 0.9]) - 0.5
    rr, cc, dy, dx = np.meshgrid(np.arange(h), np.arange(w), offsets, offsets, indexing="ij")
    centres = m.pixel_centers(rr.ravel(), cc.ravel())
    xy = centres + np.column_stack([dx.ravel(), -dy.ravel()]) * res
    z = down_hits(scene.vertices, scene.faces, xy).reshape(rr.shape)
    expected = np.where(solid, H, 0.0)[:, :, None, None] * np.ones(rr.shape)
    np.testing.assert_allclose(z, expected, atol=1e-9)
    # outside the map there is nothing
    outside = np.array(
        [
            [-1.05, 2.25],
            [-1.0 + w * res + 0.05, 2.25],
            [-0.5, 2.0 - 0.05],
            [-0.5, 2.0 + h * res + 0.05],
        ]
    )
    assert np.isnan(down_hits(scene.vertices, scene.faces, outside)).all()


def cell_of(m, xy):
    """(row, col) of the image pixel containing world points (yaw 0 only), -1 outside."""
    res, (ox, oy, _) = m.resolution, m.origin
    h, w = m.state.shape
    col = np.floor((xy[:, 0] - ox) / res).astype(int)
    row = h - 1 - np.floor((xy[:, 1] - oy) / res).astype(int)
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    return np.where(inside, row, -1), np.where(inside, col, -1)


def test_side_faces_outward_and_only_at_free_boundaries(tmp_path):
    res = 0.1
    path = write_map(tmp_path, PATTERN, resolution=res, origin=(0.3, -0.2, 0.0))
    m = read_ros_map(path)
    scene = load_ros_map(path)
    tri = scene.triangles
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(n, axis=1)
    n = n / (2 * area)[:, None]
    assert (area > 0).all()
    vertical = np.abs(n[:, 2]) < 1e-9
    horizontal = np.abs(np.abs(n[:, 2]) - 1) < 1e-9
    assert (vertical | horizontal).all()
    assert (n[horizontal, 2] > 0).all()  # floor and tops face up; no bottom faces
    tops = horizontal & (np.abs(tri[:, :, 2] - H).max(axis=1) < 1e-9)
    floors = horizontal & (np.abs(tri[:, :, 2]).max(axis=1) < 1e-9)
    assert (tops | floors | vertical).all()
    solid = m.state != F
    # top area = solid area; floor area = map area
    assert area[tops].sum() == pytest.approx(solid.sum() * res**2)
    assert area[floors].sum() == pytest.approx(solid.size * res**2)
    # every vertical face: solid just behind it, free (or outside the map) just in front
    c = tri[vertical].mean(axis=1)[:, :2]
    nv = n[vertical, :2]
    r_in, c_in = cell_of(m, c - 1e-4 * nv)
    r_out, c_out = cell_of(m, c + 1e-4 * nv)
    assert (r_in >= 0).all() and solid[r_in, c_in].all()
    assert ((r_out < 0) | ~solid[np.maximum(r_out, 0), np.maximum(c_out, 0)]).all()
    assert np.allclose(tri[vertical][:, :, 2].min(axis=1), 0.0)
    assert np.allclose(tri[vertical][:, :, 2].max(axis=1), H)
    # total side length = number of pixel edges between solid and free-or-outside
    pad = np.zeros((solid.shape[0] + 2, solid.shape[1] + 2), bool)
    pad[1:-1, 1:-1] = solid
    edges = (pad[:, 1:] != pad[:, :-1]).sum() + (pad[1:, :] != pad[:-1, :]).sum()
    assert area[vertical].sum() == pytest.approx(edges * res * H)


def test_rays_hit_front_faces_from_free_space_and_back_faces_from_inside(tmp_path):
    res = 0.1
    path = write_map(tmp_path, PATTERN, resolution=res)
    m = read_ros_map(path)
    scene = load_ros_map(path)
    # from free pixel (3, 2) at 1 m height towards +x: the occupied pixel (3, 3) at 0.5 res
    start = np.append(m.pixel_centers(3, 2), 1.0)
    t, normals = ray_hits(scene.vertices, scene.faces, [start], [[1.0, 0.0, 0.0]])
    first = int(np.argmin(t[0]))
    assert t[0, first] == pytest.approx(0.5 * res)
    assert normals[first] @ [1.0, 0.0, 0.0] < 0  # front face
    # from inside the wall (pixel (1, 2)) upwards: the first hit is a back face (the top)
    inside = np.append(m.pixel_centers(1, 2), 1.0)
    t, normals = ray_hits(scene.vertices, scene.faces, [inside], [[0.0, 0.0, 1.0]])
    first = int(np.argmin(t[0]))
    assert t[0, first] == pytest.approx(H - 1.0)
    assert normals[first] @ [0.0, 0.0, 1.0] > 0  # back face for this ray
    # sideways from inside the wall (-y: down the image through rows 2 and 3): a back face too
    t, normals = ray_hits(scene.vertices, scene.faces, [inside], [[0.0, -1.0, 0.0]])
    first = int(np.argmin(t[0]))
    assert t[0, first] == pytest.approx(1.5 * res)
    assert normals[first] @ [0.0, -1.0, 0.0] > 0


def test_rectangles_are_merged(tmp_path):
    pixels = np.full((8, 9), 254, dtype=np.uint8)
    pixels[2:6, 3:7] = 0  # one 4 x 4 block
    scene = load_ros_map(write_map(tmp_path, pixels))
    # floor quad + top quad + 4 side quads, 2 triangles each
    assert scene.triangle_count == 12


def test_wall_height_from_spec(tmp_path):
    pixels = np.full((4, 4), 254, dtype=np.uint8)
    pixels[1, 1] = 0
    scene = load_ros_map(write_map(tmp_path, pixels), spec=Spec(map_wall_height=1.7))
    assert scene.bounds[1, 2] == pytest.approx(1.7)


def test_origin_with_yaw(tmp_path):
    res = 0.1
    h, w = 4, 6
    pixels = np.full((h, w), 254, dtype=np.uint8)
    pixels[0, w - 1] = 0  # top-right pixel
    ox, oy = 1.0, 2.0
    path = write_map(tmp_path, pixels, resolution=res, origin=(ox, oy, math.pi / 2))
    m = read_ros_map(path)
    assert m.origin == (1.0, 2.0, pytest.approx(math.pi / 2))
    # map-frame centre ((w - 0.5) res, (h - 0.5) res) rotated by +90 deg about the origin
    expected = np.array([ox - (h - 0.5) * res, oy + (w - 0.5) * res])
    np.testing.assert_allclose(m.pixel_centers(0, w - 1), expected, atol=1e-12)
    # lower-left pixel (row h-1, col 0): centre at (0.5, 0.5) res in the map frame
    np.testing.assert_allclose(
        m.pixel_centers(h - 1, 0), [ox - 0.5 * res, oy + 0.5 * res], atol=1e-12
    )
    scene = load_ros_map(path)
    z = down_hits(
        scene.vertices, scene.faces, [expected, [ox + (w - 0.5) * res, oy + (h - 0.5) * res]]
    )
    assert z[0] == pytest.approx(H)  # the wall is at the rotated place
    assert np.isnan(z[1])  # not at the unrotated one (outside the rotated map)
    lo, hi = scene.bounds
    np.testing.assert_allclose(lo[:2], [ox - h * res, oy], atol=1e-12)
    np.testing.assert_allclose(hi[:2], [ox, oy + w * res], atol=1e-12)


def test_map_mesh_is_a_function_of_the_map(tmp_path):
    m = read_ros_map(write_map(tmp_path, PATTERN))
    v, f = map_mesh(m, 2.0)
    assert v.dtype == np.float64 and f.dtype == np.int32
    assert v[:, 2].max() == 2.0


# --------------------------------------------------------------------------- shared maps


def source_fractions(yaml_path: Path):
    text = (yaml_path.parent / "SOURCE.txt").read_text()
    m = re.search(r"fraction_occupied/free/unknown[^:]*:\s*([\d.]+) / ([\d.]+) / ([\d.]+)", text)
    assert m, f"no fractions in {yaml_path.parent / 'SOURCE.txt'}"
    return tuple(float(x) for x in m.groups())


def test_shared_map_files_present():
    folder = scenes_dir()
    found = sorted(str(p.relative_to(folder)) for p in folder.glob("*/*.yaml"))
    assert found == sorted(SHARED_MAPS)


@pytest.mark.parametrize("rel", SHARED_MAPS)
def test_shared_map_loads(rel):
    path = scenes_dir() / rel
    m = read_ros_map(path)
    occ, free, unk = source_fractions(path)
    assert (m.state == X).mean() == pytest.approx(occ, abs=6e-4)
    assert (m.state == F).mean() == pytest.approx(free, abs=6e-4)
    assert (m.state == U).mean() == pytest.approx(unk, abs=6e-4)
    scene = load_ros_map(path)  # its time: benchmarks/bench_rosmaps.py
    assert 0 < scene.triangle_count < 2_000_000
    assert scene.kind == "rosmap" and scene.floor_height == 0.0
    assert scene.scene_id == path.stem and scene.source == str(path)
    assert scene.source_files == (str(path), str(m.image))
    assert scene.sha256 == files_digest([path, m.image])
    # extent in metres: the map's size, rotated by its yaw about the origin
    h, w = m.state.shape
    corners = m.map_to_world(np.array([[0, 0], [w, 0], [w, h], [0, h]]) * m.resolution)
    lo, hi = scene.bounds
    np.testing.assert_allclose(lo[:2], corners.min(axis=0), atol=1e-9)
    np.testing.assert_allclose(hi[:2], corners.max(axis=0), atol=1e-9)
    assert lo[2] == 0.0 and hi[2] == pytest.approx(2.5)
    assert 10.0 < max(hi[:2] - lo[:2]) < 100.0


@pytest.mark.parametrize("rel", SHARED_MAPS)
def test_plain_pgm_pixels_are_pillows(rel):
    """The numpy reader of plain (P2) PGM gives Pillow's array for every shared map it takes
    (levinelobby.pgm is plain), and declines every other image."""
    image = read_ros_map(scenes_dir() / rel).image
    data = image.read_bytes()
    pixels = plain_pgm_pixels(data)
    if not data.startswith(b"P2"):
        assert pixels is None
        return
    assert pixels is not None
    with Image.open(image) as opened:
        np.testing.assert_array_equal(pixels, np.asarray(opened))
    assert pixels.dtype == np.uint8


@pytest.mark.parametrize(
    "text, taken",
    [
        (b"P2\n# made by hand\n3 2\n# max\n255\n0 12 255\n254 100 7\n", True),
        (b"P2 3 2 255 0 12 255 254 100 7", True),
        (b"P2\n3 2\n255\n0 12 255\n# a comment among the pixels\n254 100 7\n", False),
        (b"P2\n3 2\n15\n0 12 15\n14 10 7\n", False),  # Pillow scales maxval 15 to 255
        (b"P2\n3 2\n255\n0 12 255\n254 100 7 9\n", False),  # a pixel too many
    ],
)
def test_plain_pgm_pixels_on_hand_made_files(tmp_path, text, taken):
    """What the numpy reader takes it reads as Pillow does; what it declines Pillow reads."""
    path = tmp_path / "m.pgm"
    path.write_bytes(text)
    pixels = plain_pgm_pixels(text)
    with Image.open(path) as opened:
        pillow = np.asarray(opened)
    assert (pixels is not None) == taken
    if taken:
        np.testing.assert_array_equal(pixels, pillow)


def test_a_plain_pgm_map_reads_the_same_as_through_pillow(tmp_path, monkeypatch):
    """read_ros_map's states of a plain PGM map are those of the Pillow path."""
    import sos_bench.scenes.rosmaps as rosmaps

    path = scenes_dir() / "upenn_levine_lobby/levinelobby.yaml"
    fast = read_ros_map(path)
    monkeypatch.setattr(rosmaps, "plain_pgm_pixels", lambda data: None)
    slow = read_ros_map(path)
    np.testing.assert_array_equal(fast.state, slow.state)


def test_stata_basement_yaw():
    path = scenes_dir() / "mit_stata_basement/stata_basement.yaml"
    m = read_ros_map(path)
    assert m.origin == (25.9, 48.5, 3.14)
    h, w = m.state.shape
    assert (h, w) == (1300, 1730)
    # yaw 3.14: the lower-left pixel lies just below-left of the origin, rotated by ~180 deg
    ll = m.pixel_centers(h - 1, 0)
    c, s = math.cos(3.14), math.sin(3.14)
    d = 0.5 * 0.0504
    np.testing.assert_allclose(ll, [25.9 + c * d - s * d, 48.5 + s * d + c * d], atol=1e-12)
    assert ll[0] < 25.9
    scene = load_scene(str(path))
    assert scene.bounds[1, 0] == pytest.approx(25.9, abs=0.2)
    assert scene.bounds[0, 0] == pytest.approx(25.9 - w * 0.0504, abs=0.3)


def test_willow_2010_grey_walls_stay_walls():
    """Only 0.2 % of cells are occupied; the grey (unknown) rest of the walls must not be free."""
    path = scenes_dir() / "willow_garage_2010/willow-2010-02-18-0.10.yaml"
    m = read_ros_map(path)
    img = np.asarray(Image.open(m.image), dtype=np.float64)
    p = (255 - img) / 255
    grey = (p >= 0.196) & (p <= 0.65)
    assert grey.any()
    assert (m.state[grey] == U).all()
    assert (m.state[(p < 0.196)] == F).all()


# --------------------------------------------------------------------------- bad input


def check_error(path, match):
    with pytest.raises(SceneError, match=match) as err:
        load_ros_map(path)
    assert Path(path).name in str(err.value)
    return str(err.value)


def test_missing_yaml(tmp_path):
    check_error(tmp_path / "nomap.yaml", "not found")
    with pytest.raises(SceneError, match=r"nomap\.yaml"):
        load_scene(str(tmp_path / "nomap.yaml"))


def test_yaml_not_a_mapping(tmp_path):
    path = tmp_path / "list.yaml"
    path.write_text("- image: m.pgm\n- resolution: 0.05\n")
    check_error(path, "not a mapping")
    scalar = tmp_path / "scalar.yaml"
    scalar.write_text("just a string\n")
    check_error(scalar, "not a mapping")
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    check_error(empty, "not a mapping")


def test_malformed_yaml(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("image: m.pgm\nresolution: [0.05\norigin: {x\n")
    check_error(path, "malformed")


@pytest.mark.parametrize("key", ["image", "resolution", "origin"])
def test_missing_required_key(tmp_path, key):
    path = write_map(tmp_path, PATTERN)
    text = "".join(
        line + "\n" for line in path.read_text().splitlines() if not line.startswith(key + ":")
    )
    path.write_text(text)
    msg = check_error(path, f"no '{key}' key")
    assert key in msg


def test_image_missing(tmp_path):
    path = write_map(tmp_path, PATTERN)
    (tmp_path / "m.pgm").unlink()
    msg = check_error(path, "not found")
    assert "m.pgm" in msg


def test_image_relative_to_yaml_folder(tmp_path, monkeypatch):
    sub = tmp_path / "maps"
    sub.mkdir()
    path = write_map(sub, PATTERN)
    monkeypatch.chdir(tmp_path)
    assert read_ros_map(Path("maps") / path.name).image == Path("maps") / "m.pgm"


def test_unreadable_image(tmp_path):
    path = write_map(tmp_path, PATTERN)
    (tmp_path / "m.pgm").write_bytes(b"not an image at all \x00\xff" * 5)
    msg = check_error(path, "cannot read the map image")
    assert "m.pgm" in msg
    # a truncated pgm
    big = np.full((200, 300), 254, dtype=np.uint8)
    path = write_map(tmp_path, big, name="t")
    data = (tmp_path / "t.pgm").read_bytes()
    (tmp_path / "t.pgm").write_bytes(data[: len(data) // 2])
    check_error(path, "cannot read the map image")


@pytest.mark.parametrize("res", [0, -0.05])
def test_bad_resolution(tmp_path, res):
    check_error(write_map(tmp_path, PATTERN, resolution=res), "resolution must be > 0")


def test_non_numeric_resolution_and_origin(tmp_path):
    path = write_map(tmp_path, PATTERN)
    path.write_text(path.read_text().replace("resolution: 0.1", "resolution: fine"))
    check_error(path, "resolution must be a number")
    path = write_map(tmp_path, PATTERN, name="o")
    path.write_text(path.read_text().replace("origin: [0.0, 0.0, 0.0]", "origin: [0.0, 0.0]"))
    check_error(path, r"origin must be \[x, y, yaw\]")


def test_no_free_cell(tmp_path):
    msg = check_error(
        write_map(tmp_path, np.full((5, 5), 205, dtype=np.uint8)),
        "no free cells at free_thresh=0.196",
    )
    assert "negate" in msg
    # a map written with the opposite convention: everything free becomes occupied
    check_error(
        write_map(tmp_path, np.full((5, 5), 254, dtype=np.uint8), name="n", negate=1),
        "no free cells",
    )


def test_bad_mode_negate_thresholds(tmp_path):
    msg = check_error(write_map(tmp_path, PATTERN, mode="trinay"), "unknown mode")
    assert "Did you mean 'trinary'" in msg
    check_error(write_map(tmp_path, PATTERN, name="n", negate=2), "negate must be 0 or 1")
    check_error(
        write_map(tmp_path, PATTERN, name="t", occ=0.1, free=0.5), "must not exceed occupied_thresh"
    )
    check_error(write_map(tmp_path, PATTERN, name="u", occ=1.5), r"must be in \[0, 1\]")
