"""ROS map_server occupancy maps (YAML + .pgm/.png) as a walled ``Scene``.

Reading (``read_ros_map``) follows map_server / nav2 map_io:

* YAML keys: ``image`` (relative to the YAML's folder, or absolute; either way beside the YAML or
  below it, else refused before it is opened), ``resolution`` (m/px),
  ``origin`` [x, y, yaw] (the pose of the lower-left pixel's outer corner), ``negate`` (default 0),
  ``occupied_thresh`` (default 0.65), ``free_thresh`` (default 0.196), ``mode``
  (trinary | scale | raw, default trinary). ``image``, ``resolution`` and ``origin`` are required.
* A pixel's value v is the mean of its colour channels (grey: the value; RGB(A): mean of R, G, B;
  alpha is not averaged in). 16-bit images are scaled to 0..255.
* trinary and scale: p = (255 - v) / 255 (negate = 0) or v / 255 (negate = 1);
  p > occupied_thresh: occupied; p < free_thresh: free; otherwise unknown (scale mode's
  in-between probabilities are unknown here too). In scale mode a pixel that is not fully
  opaque is unknown, as in nav2.
* raw: v (rounded) is the occupancy in percent, 0..100 (negate is ignored, as in nav2):
  v/100 < free_thresh: free; v/100 > occupied_thresh: occupied; otherwise, and for v > 100
  (e.g. 255), unknown.
* Unknown is never free.

Geometry (``map_mesh``): image row 0 is the top of the map; pixel (row r, col c) covers map-frame
x in [c, c+1] * res, y in [H-1-r, H-r] * res, and world = origin_xy + R(yaw) @ map_xy. The mesh is
one floor quad (normal +z) at z = 0 under the whole map, and walls ``spec.map_wall_height`` high
over every occupied or unknown cell: the cells are merged into rectangles (runs of each row,
merged with identical runs of the following rows) that get a top face (normal +z), and vertical
faces are emitted only along the boundary between a wall cell and a free cell or the map edge
(maximal straight stretches), all with outward normals. Walls have no bottom face: the floor
quad lies under them.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from ..errors import SceneError, did_you_mean
from ..spec import DEFAULT_SPEC, Spec
from .scene import Scene, files_digest

__all__ = [
    "FREE",
    "OCCUPIED",
    "PGM_MODES",
    "UNKNOWN",
    "RosMap",
    "load_ros_map",
    "map_mesh",
    "occupancy_mesh",
    "read_ros_map",
]

FREE = 0
OCCUPIED = 1
UNKNOWN = -1
PGM_MODES = ("trinary", "scale", "raw")
DEFAULTS = {"negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary"}
REQUIRED = ("image", "resolution", "origin")


@dataclass(frozen=True, eq=False)
class RosMap:
    """A classified ROS map.

    state: int8 [H, W] in IMAGE row order (row 0 = top of the map): 0 free, 1 occupied,
        -1 unknown.
    resolution: m per pixel. origin: (x, y, yaw) of the lower-left corner of the map.
    image: path of the image file. yaml_path: path of the YAML file.
    """

    state: np.ndarray
    resolution: float
    origin: tuple[float, float, float]
    image: Path
    yaml_path: Path
    mode: str = "trinary"
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196

    def __post_init__(self) -> None:
        s = np.ascontiguousarray(self.state, dtype=np.int8)
        s.setflags(write=False)
        object.__setattr__(self, "state", s)

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.state.shape)

    @property
    def free(self) -> np.ndarray:
        return self.state == FREE

    @property
    def occupied(self) -> np.ndarray:
        return self.state == OCCUPIED

    @property
    def unknown(self) -> np.ndarray:
        return self.state == UNKNOWN

    @property
    def rotation(self) -> np.ndarray:
        """float64 [2, 2]: map frame -> world frame rotation by the origin's yaw."""
        c, s = math.cos(self.origin[2]), math.sin(self.origin[2])
        return np.array([[c, -s], [s, c]])

    def map_to_world(self, xy: npt.ArrayLike) -> np.ndarray:
        """World x, y of map-frame points xy [..., 2] (map frame: lower-left corner at 0, 0)."""
        points = np.asarray(xy, dtype=np.float64)
        return points @ self.rotation.T + np.asarray(self.origin[:2], dtype=np.float64)

    def pixel_centers(self, rows: npt.ArrayLike, cols: npt.ArrayLike) -> np.ndarray:
        """World x, y [..., 2] of the centres of image pixels (rows, cols)."""
        r = np.asarray(rows, dtype=np.float64)
        c = np.asarray(cols, dtype=np.float64)
        h = self.state.shape[0]
        xy = np.stack([(c + 0.5) * self.resolution, (h - 1 - r + 0.5) * self.resolution], axis=-1)
        return self.map_to_world(xy)


# --------------------------------------------------------------------------- reading


def _number(data: dict, key: str, source: str, name: str) -> float:
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SceneError(source, f"{name}: {key} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise SceneError(source, f"{name}: {key} must be finite, got {value!r}")
    return value


def _parse_yaml(path: Path, source: str) -> dict:
    import yaml

    name = path.name
    if not path.exists():
        raise SceneError(source, f"map YAML not found: {name!r}")
    if not path.is_file():
        raise SceneError(source, f"{name!r} is not a file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(source, f"cannot read the map YAML {name!r}: {exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        detail = " ".join(str(exc).split())
        raise SceneError(source, f"the map YAML {name!r} is malformed: {detail[:300]}") from None
    if not isinstance(data, dict):
        raise SceneError(
            source,
            f"the map YAML {name!r} is not a mapping of keys to values "
            f"(got {type(data).__name__}); expected image, resolution, origin, "
            "negate, occupied_thresh, free_thresh",
        )
    for key in REQUIRED:
        if key not in data:
            hint = did_you_mean(key, [str(k) for k in data])
            raise SceneError(
                source,
                f"the map YAML {name!r} has no {key!r} key (required: "
                f"{', '.join(REQUIRED)}).{hint}",
            )
    return data


_PLAIN_PGM_HEADER = re.compile(
    rb"P2(?:\s|#[^\n]*\n)+(\d+)(?:\s|#[^\n]*\n)+(\d+)(?:\s|#[^\n]*\n)+(\d+)\s"
)


def plain_pgm_pixels(data: bytes) -> np.ndarray | None:
    """The uint8 [H, W] pixels of a plain (ASCII, ``P2``) PGM of maxval 255 without comments
    among its pixels, as Pillow decodes it; None for any other file (Pillow reads those). Pillow
    parses plain PGM token by token in Python (0.75 s for levinelobby.pgm's 578,512 pixels, at
    every load of that building), numpy in a fraction of it."""
    header = _PLAIN_PGM_HEADER.match(data)
    if header is None or b"#" in data[header.end() :]:
        return None
    width, height, maxval = (int(g) for g in header.groups())
    tokens = data[header.end() :].split()
    if maxval != 255 or width * height == 0 or len(tokens) != width * height:
        return None
    try:
        values = np.array(tokens).astype(np.int64)
    except ValueError:
        return None
    if values.min() < 0 or values.max() > 255:
        return None
    return values.astype(np.uint8).reshape(height, width)


def _read_pixels(image: Path, source: str, yaml_name: str) -> tuple[np.ndarray, np.ndarray]:
    """(value float64 [H, W] in 0..255, opaque bool [H, W])."""
    from PIL import Image, UnidentifiedImageError

    if image.suffix.lower() == ".pgm":
        try:
            plain = plain_pgm_pixels(image.read_bytes())
        except OSError as exc:
            raise SceneError(
                source, f"cannot read the map image {image.name!r} named in {yaml_name!r}: {exc}"
            ) from None
        if plain is not None:
            return plain.astype(np.float64), np.ones(plain.shape, dtype=bool)
    try:
        with Image.open(image) as opened:
            opened.load()
            im: Image.Image = opened
            mode = im.mode
            if mode in ("P", "PA"):
                im = im.convert("RGBA")
                mode = "RGBA"
            elif mode == "1":
                im = im.convert("L")
                mode = "L"
            elif mode not in ("L", "LA", "RGB", "RGBA", "I", "F") and not mode.startswith("I;16"):
                im = im.convert("RGB")
                mode = "RGB"
            arr = np.asarray(im)
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as exc:
        raise SceneError(
            source, f"cannot read the map image {image.name!r} named in {yaml_name!r}: {exc}"
        ) from None
    if mode.startswith("I") or mode == "F":
        arr = arr.astype(np.float64)
        if mode != "F" and arr.max(initial=0) > 255:
            arr = arr / 257.0  # 16-bit grey -> 0..255
        return arr, np.ones(arr.shape, dtype=bool)
    arr = arr.astype(np.float64)
    if arr.ndim == 2:
        return arr, np.ones(arr.shape, dtype=bool)
    if mode == "LA":
        return arr[..., 0], arr[..., 1] >= 255
    value = arr[..., :3].mean(axis=2)
    opaque = arr[..., 3] >= 255 if arr.shape[2] == 4 else np.ones(value.shape, dtype=bool)
    return value, opaque


def classify(
    value: np.ndarray,
    *,
    negate: bool = False,
    occupied_thresh: float = 0.65,
    free_thresh: float = 0.196,
    mode: str = "trinary",
    opaque: np.ndarray | None = None,
) -> np.ndarray:
    """int8 states (0 free, 1 occupied, -1 unknown) of pixel values 0..255 by map_server's rules."""
    value = np.asarray(value, dtype=np.float64)
    state = np.full(value.shape, UNKNOWN, dtype=np.int8)
    if mode == "raw":
        v = np.rint(value)
        valid = v <= 100
        p = v / 100.0
        state[valid & (p < free_thresh)] = FREE
        state[valid & (p > occupied_thresh)] = OCCUPIED
        return state
    p = value / 255.0 if negate else (255.0 - value) / 255.0
    state[p < free_thresh] = FREE
    state[p > occupied_thresh] = OCCUPIED
    if mode == "scale" and opaque is not None:
        state[~np.asarray(opaque, dtype=bool)] = UNKNOWN
    return state


def read_ros_map(path: str | Path) -> RosMap:
    """Read and classify a ROS map_server map (see the module docstring for the rules)."""
    path = Path(path)
    source = str(path)
    name = path.name
    data = _parse_yaml(path, source)

    image_value = data["image"]
    if not isinstance(image_value, str) or not image_value.strip():
        raise SceneError(source, f"{name}: image must be a file name, got {image_value!r}")
    image = Path(image_value.strip())
    if not image.is_absolute():
        image = path.parent / image
    folder = os.path.realpath(path.parent)
    if os.path.commonpath([folder, os.path.realpath(image)]) != folder:  # nothing opened yet
        raise SceneError(
            source,
            f"{name}: the map image {str(image_value)!r} lies outside the "
            "YAML's folder; a map's image must sit beside the YAML or below it",
        )

    resolution = _number(data, "resolution", source, name)
    if resolution <= 0:
        raise SceneError(
            source, f"{name}: resolution must be > 0 (m per pixel), got {data['resolution']!r}"
        )

    origin = data["origin"]
    if (
        not isinstance(origin, (list, tuple))
        or len(origin) != 3
        or any(isinstance(o, bool) or not isinstance(o, (int, float)) for o in origin)
        or not all(math.isfinite(float(o)) for o in origin)
    ):
        raise SceneError(
            source, f"{name}: origin must be [x, y, yaw] (three numbers), got {origin!r}"
        )
    origin = tuple(float(o) for o in origin)

    params: dict[str, object] = dict(DEFAULTS)
    params.update({k: data[k] for k in DEFAULTS if k in data and data[k] is not None})
    negate = params["negate"]
    if isinstance(negate, bool):
        negate = int(negate)
    if negate not in (0, 1):
        raise SceneError(source, f"{name}: negate must be 0 or 1, got {params['negate']!r}")
    thresholds: dict[str, float] = {}
    for key in ("occupied_thresh", "free_thresh"):
        thresholds[key] = _number(params, key, source, name)
        if not 0.0 <= thresholds[key] <= 1.0:
            raise SceneError(source, f"{name}: {key} must be in [0, 1], got {thresholds[key]!r}")
    occ_t, free_t = thresholds["occupied_thresh"], thresholds["free_thresh"]
    if free_t > occ_t:
        raise SceneError(
            source, f"{name}: free_thresh ({free_t:g}) must not exceed occupied_thresh ({occ_t:g})"
        )
    mode = str(params["mode"]).strip().lower()
    if mode not in PGM_MODES:
        raise SceneError(
            source,
            f"{name}: unknown mode {params['mode']!r}; use one of "
            f"{', '.join(PGM_MODES)}." + did_you_mean(mode, PGM_MODES),
        )

    if not image.exists():
        raise SceneError(
            source,
            f"the map image {str(image_value)!r} named in {name!r} was "
            f"not found (looked for {image})",
        )
    if not image.is_file():
        raise SceneError(
            source, f"the map image {str(image_value)!r} named in {name!r} is not a file"
        )
    value, opaque = _read_pixels(image, source, name)
    if value.size == 0:
        raise SceneError(source, f"the map image {image.name!r} named in {name!r} is empty")
    state = classify(
        value,
        negate=bool(negate),
        occupied_thresh=occ_t,
        free_thresh=free_t,
        mode=mode,
        opaque=opaque,
    )
    if not (state == FREE).any():
        n_occ = int((state == OCCUPIED).sum())
        n_unk = int((state == UNKNOWN).sum())
        raise SceneError(
            source,
            f"{name}: no free cells at free_thresh={free_t:g} "
            f"(occupied_thresh={occ_t:g}, negate={negate}, mode={mode}; "
            f"{n_occ} occupied, {n_unk} unknown of {state.size}); check "
            "negate/thresholds",
        )
    return RosMap(
        state=state,
        resolution=resolution,
        origin=origin,
        image=image,
        yaml_path=path,
        mode=mode,
        negate=bool(negate),
        occupied_thresh=occ_t,
        free_thresh=free_t,
    )


# --------------------------------------------------------------------------- mesh


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Runs of True along axis 1 of a 2D bool array: (line, start, stop) int64 arrays."""
    n = mask.shape[0]
    pad = np.zeros((n, mask.shape[1] + 2), dtype=np.int8)
    pad[:, 1:-1] = mask
    d = np.diff(pad, axis=1)
    line, start = np.nonzero(d == 1)
    _, stop = np.nonzero(d == -1)
    return line.astype(np.int64), start.astype(np.int64), stop.astype(np.int64)


def _rectangles(solid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Greedy rectangles covering ``solid``: (r0, r1, c0, c1), rows r0..r1-1, cols c0..c1-1."""
    rows, c0, c1 = _runs(solid)
    if len(rows) == 0:
        e = np.zeros(0, dtype=np.int64)
        return e, e, e, e
    order = np.lexsort((rows, c1, c0))
    rows, c0, c1 = rows[order], c0[order], c1[order]
    new = np.ones(len(rows), dtype=bool)
    new[1:] = (c0[1:] != c0[:-1]) | (c1[1:] != c1[:-1]) | (rows[1:] != rows[:-1] + 1)
    first = np.flatnonzero(new)
    last = np.append(first[1:] - 1, len(rows) - 1)
    return rows[first], rows[last] + 1, c0[first], c1[first]


def _vertical_quads(a_xy: np.ndarray, b_xy: np.ndarray, height: float) -> np.ndarray:
    """Corners [K, 4, 3] of vertical quads A0, B0, Bh, Ah (normal to the right of A->B)."""
    k = len(a_xy)
    q = np.zeros((k, 4, 3))
    q[:, 0, :2] = a_xy
    q[:, 1, :2] = b_xy
    q[:, 2, :2] = b_xy
    q[:, 3, :2] = a_xy
    q[:, 2:, 2] = height
    return q


def map_mesh(
    rosmap: RosMap, wall_height: float = DEFAULT_SPEC.map_wall_height
) -> tuple[np.ndarray, np.ndarray]:
    """(vertices float64 [N, 3], faces int32 [M, 3]): floor and walls of a map, world frame."""
    return occupancy_mesh(rosmap.state, rosmap.resolution, rosmap.map_to_world, wall_height)


def occupancy_mesh(
    state: np.ndarray,
    res: float,
    map_to_world: Callable[[np.ndarray], np.ndarray],
    wall_height: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Floor and walls (``map_mesh``'s rules) of an int8 state image [H, W] (row 0 at the top)
    of ``res`` m cells; ``map_to_world`` maps map-frame x, y [K, 2] to world x, y."""
    h, w = state.shape
    solid = state != FREE
    quads: list[np.ndarray] = []

    # floor: the whole map extent at z = 0, counter-clockwise from above
    floor = np.zeros((1, 4, 3))
    floor[0, :, :2] = [[0, 0], [w * res, 0], [w * res, h * res], [0, h * res]]
    quads.append(floor)

    # wall tops: one quad per rectangle at z = wall_height
    r0, r1, c0, c1 = _rectangles(solid)
    if len(r0):
        x0, x1 = c0 * res, c1 * res
        y0, y1 = (h - r1) * res, (h - r0) * res
        top = np.zeros((len(r0), 4, 3))
        top[:, :, 2] = wall_height
        top[:, 0, :2] = np.stack([x0, y0], 1)
        top[:, 1, :2] = np.stack([x1, y0], 1)
        top[:, 2, :2] = np.stack([x1, y1], 1)
        top[:, 3, :2] = np.stack([x0, y1], 1)
        quads.append(top)

    pad = np.zeros((h + 2, w + 2), dtype=bool)
    pad[1:-1, 1:-1] = solid
    # vertical grid lines x = c * res (c = 0..w): left cell col c-1, right cell col c
    left, right = pad[1:-1, :-1], pad[1:-1, 1:]
    for mask, normal_plus in ((left & ~right, True), (right & ~left, False)):
        cols, ra, rb = _runs(mask.T)  # rows ra..rb-1 along line x = cols * res
        if len(cols) == 0:
            continue
        x = cols * res
        y_lo, y_hi = (h - rb) * res, (h - ra) * res
        lo, hi = np.stack([x, y_lo], 1), np.stack([x, y_hi], 1)
        # +x normal: go up in y; -x normal: go down
        quads.append(
            _vertical_quads(lo, hi, wall_height)
            if normal_plus
            else _vertical_quads(hi, lo, wall_height)
        )
    # horizontal grid lines y = (h - r) * res (r = 0..h): upper cell row r-1, lower cell row r
    upper, lower = pad[:-1, 1:-1], pad[1:, 1:-1]
    for mask, normal_minus in ((upper & ~lower, True), (lower & ~upper, False)):
        rows, ca, cb = _runs(mask)  # cols ca..cb-1 along line y = (h - rows) * res
        if len(rows) == 0:
            continue
        y = (h - rows) * res
        xa, xb = np.stack([ca * res, y], 1), np.stack([cb * res, y], 1)
        # -y normal: go +x; +y normal: go -x
        quads.append(
            _vertical_quads(xa, xb, wall_height)
            if normal_minus
            else _vertical_quads(xb, xa, wall_height)
        )

    q = np.concatenate(quads)  # [K, 4, 3], map frame
    verts = q.reshape(-1, 3)
    xy = map_to_world(verts[:, :2])
    verts = np.column_stack([xy, verts[:, 2]])
    base = np.arange(len(q), dtype=np.int64)[:, None] * 4
    faces = np.concatenate(
        [base + np.array([0, 1, 2]), base + np.array([0, 2, 3])], axis=1
    ).reshape(-1, 3)
    return verts, faces.astype(np.int32)


def load_ros_map(path: str | Path, *, spec: Spec | None = DEFAULT_SPEC) -> Scene:
    """Load a ROS map YAML as a ``Scene`` (kind 'rosmap'): floor at z = 0 and walls
    ``spec.map_wall_height`` high over occupied and unknown cells, as the map gives it: the
    ceiling that ``load_scene`` adds by default comes from ``ceilings.apply_ceiling``."""
    spec = spec or DEFAULT_SPEC
    path = Path(path)
    rosmap = read_ros_map(path)
    vertices, faces = map_mesh(rosmap, spec.map_wall_height)
    files = [path, rosmap.image]
    return Scene(
        vertices=vertices,
        faces=faces,
        floor_height=0.0,
        scene_id=path.stem,
        source=str(path),
        sha256=files_digest(files),
        kind="rosmap",
        source_files=tuple(str(p) for p in files),
    )
