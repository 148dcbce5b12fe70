"""Habitat interoperability: episode sets to and from habitat-lab's PointNav-v1 datasets.

Layout (habitat-lab ``PointNavDatasetV1``, e.g. ``data/datasets/pointnav/gibson/v1/``)::

    OUT_DIR/{split}/{split}.json.gz            {"episodes": [], "sos_bench": {...}}  (stub)
    OUT_DIR/{split}/content/{scene}.json.gz    {"episodes": [...]}  one file per scene

habitat-lab reads the per-scene files whenever ``content/`` exists beside the split file
(``{scene}`` is the scene_id's file name without extension) and otherwise the split file's own
``episodes``; ``import_habitat`` reads both forms the same way. The stub's extra ``sos_bench``
key (the episode file's metadata: spec, generator, scenes) is ignored by habitat-lab.

Frames. Our world is z-up; habitat's is y-up with the agent looking along -z. A point maps by
``(x, y, z) -> (x, z, -y)`` (``z_up_to_habitat``; a proper rotation, the inverse of the y-up
mesh conversion of docs/spec.md). A heading yaw (counter-clockwise from +x, seen from above)
is the rotation by ``a = yaw - pi/2`` about habitat's +y, stored as the quaternion
``[0, sin(a/2), 0, cos(a/2)]`` (x, y, z, w), as habitat-lab's own generator writes them: it turns
habitat's forward (0, 0, -1) into (-sin a, 0, -cos a) = (cos yaw, 0, -sin yaw), the image of our
heading (cos yaw, sin yaw, 0). Both angles grow with a left turn.

Episodes. ``episode_id`` is ours; ``scene_id`` is the scene's file name (``scene_prefix`` in
front), relative to habitat's ``scenes_dir``; ``start_position`` is S on the floor;
``goals`` is one goal at T's floor point (the point below the 3D target), radius 0.2 m
(habitat's PointNav success distance); ``info`` holds ``geodesic_distance`` (our navigation
path length S -> T's floor point, habitat's meaning) and our ground truth: ``target_height``,
``target_position`` and ``inspection_goal`` (habitat frame), ``inspection_path_length``,
``navigation_path_length``, ``navigation_visible_length``, ``visible_cell_count``,
``euclidean_distance``, ``geodesic_ratio``, ``seed``, ``start_yaw``, ``split``,
``sos_scene_id``, ``scene_sha256`` and ``sos_bench_schema_version``.

Files are deterministic (sorted keys, compact JSON, gzip with mtime 0 and no file name) and
written atomically.
"""

from __future__ import annotations

import gzip
import io
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import SceneError, SchemaError, SosBenchError
from ..io_utils import atomic_write_bytes
from ..seeds import spawn_seeds
from ..spec import DEFAULT_SPEC, Spec

FORMAT = "habitat-pointnav-v1"
HABITAT_FORWARD = (0.0, 0.0, -1.0)
"""The agent's forward axis in habitat's frame."""
HABITAT_UP = (0.0, 1.0, 0.0)
DEFAULT_SCENE_PATH_PREFIX = "data/scene_datasets/"
"""habitat-lab strips this from scene_ids before joining them to ``scenes_dir``."""
GOAL_RADIUS = 0.2
"""m: radius written on each goal (habitat's DD-PPO PointNav success distance)."""
MARKER = "sos_bench_schema_version"
"""info key that marks an episode written by ``export_habitat``."""
START_SNAP = 0.1
"""m: an imported start outside the navigable grid moves to the nearest free cell centre
within this distance; farther starts are dropped."""
FLOOR_TOLERANCE = 0.5
"""m: an imported start or goal whose height differs more from the scene's floor is on another
storey (habitat's generator's same-floor limit) and is dropped."""

DROP_RULES = ("duplicate_id", "other_floor", "start_not_navigable", "zero_distance",
              "target_unreachable", "no_goal", "never_visible")
"""Import rules whose breach leaves no ground truth (or a non-finite column): row dropped."""
FLAG_RULES = ("start_snapped", "target_not_navigable", "distance", "ratio", "visible_at_start")
"""Import rules that are only reported: the row is kept with its ground truth."""

__all__ = [
    "ExportReport", "ImportReport", "HabitatFormatError", "export_habitat", "import_habitat", "z_up_to_habitat",
    "habitat_to_z_up", "yaw_to_habitat_rotation", "habitat_rotation_to_yaw", "rotate_vector",
    "read_habitat_dataset", "resolve_habitat_scene", "DROP_RULES", "FLAG_RULES",
]


class HabitatFormatError(SchemaError):
    """A habitat dataset file that cannot be read as PointNav-v1 (names the file and episode)."""


# --------------------------------------------------------------------------------------------
# frames

def z_up_to_habitat(xyz) -> np.ndarray:
    """Our world (x, y, z), z up -> habitat (x, z, -y), y up. Works on [..., 3]."""
    p = np.asarray(xyz, dtype=np.float64)
    return np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)


def habitat_to_z_up(xyz) -> np.ndarray:
    """Habitat (x, y, z), y up -> our world (x, -z, y), z up. Works on [..., 3]."""
    p = np.asarray(xyz, dtype=np.float64)
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


def yaw_to_habitat_rotation(yaw: float) -> list[float]:
    """Quaternion [x, y, z, w] of the habitat agent facing our heading ``yaw``.

    The rotation by a = yaw - pi/2 (taken in [0, 2 pi)) about habitat's +y axis.
    """
    a = (float(yaw) - math.pi / 2.0) % (2.0 * math.pi)
    return [0.0, math.sin(a / 2.0), 0.0, math.cos(a / 2.0)]


def rotate_vector(quaternion_xyzw, vector) -> np.ndarray:
    """The vector [3] rotated by the unit quaternion [x, y, z, w] (normalised first)."""
    q = np.asarray(quaternion_xyzw, dtype=np.float64).reshape(4)
    norm = float(np.linalg.norm(q))
    if not np.isfinite(norm) or norm < 1e-12:
        raise ValueError(f"not a rotation quaternion: {q.tolist()}")
    q = q / norm
    u, w = q[:3], q[3]
    v = np.asarray(vector, dtype=np.float64).reshape(3)
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def habitat_rotation_to_yaw(quaternion_xyzw) -> float:
    """Our yaw in [0, 2 pi) of a habitat agent rotation [x, y, z, w] (its forward's heading)."""
    fx, _, fz = rotate_vector(quaternion_xyzw, HABITAT_FORWARD)
    if math.hypot(fx, fz) < 1e-9:
        raise ValueError("the rotation points the agent straight up or down: no heading")
    yaw = math.atan2(-fz, fx) % (2.0 * math.pi)
    return 0.0 if yaw >= 2.0 * math.pi else yaw


# --------------------------------------------------------------------------------------------
# files

def _dumps(data) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)


def write_json_gz(path, data) -> None:
    """Deterministic gzip JSON (sorted keys, mtime 0, no file name in the header), atomically."""
    buf = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buf, mtime=0, compresslevel=9) as gz:
        gz.write(_dumps(data).encode("utf-8"))
    atomic_write_bytes(path, buf.getvalue())


def read_json_gz(path) -> dict:
    """A gzip JSON (or plain JSON) file as a dict; HabitatFormatError naming the file otherwise."""
    path = Path(path)
    if not path.is_file():
        raise HabitatFormatError(f"{path}: habitat dataset file not found")
    try:
        raw = path.read_bytes()
        if raw[:2] == b"\x1f\x8b":
            raw = gzip.decompress(raw)
        data = json.loads(raw.decode("utf-8"))
    except (OSError, EOFError, UnicodeDecodeError, ValueError) as err:
        raise HabitatFormatError(f"{path}: not a gzip JSON habitat dataset ({err})") from None
    if not isinstance(data, dict) or not isinstance(data.get("episodes"), list):
        raise HabitatFormatError(f"{path}: not a habitat dataset: expected a JSON object with "
                                 "an 'episodes' list")
    return data


def _split_name(path: Path) -> str:
    name = path.name
    for suffix in (".json.gz", ".json"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return path.stem


def read_habitat_dataset(path) -> tuple[list[tuple[Path, dict]], dict]:
    """(episodes as (file, raw dict) in habitat-lab's order, the split file's JSON).

    As habitat-lab: when the folder of ``path`` holds the content folder (``content/``, or the
    file's ``content_scenes_path``), the episodes are those of its per-scene files, sorted by
    scene name; otherwise they are the split file's own.
    """
    path = Path(path)
    data = read_json_gz(path)
    pattern = data.get("content_scenes_path", "{data_path}/content/{scene}.json.gz")
    if not isinstance(pattern, str) or "{scene}" not in pattern:
        raise HabitatFormatError(f"{path}: content_scenes_path must contain '{{scene}}'")
    head, ext = pattern.split("{scene}", 1)
    content_dir = Path(head.format(data_path=str(path.parent)))
    if content_dir.is_dir():
        files = sorted(p for p in content_dir.iterdir() if p.name.endswith(ext) and p.is_file())
        episodes = [(f, e) for f in files for e in read_json_gz(f)["episodes"]]
    else:
        episodes = [(path, e) for e in data["episodes"]]
    return episodes, data


def resolve_habitat_scene(scene_id: str, scenes_dir) -> Path:
    """The file of a habitat scene_id: ``scenes_dir/scene_id`` (without habitat's
    ``data/scene_datasets/`` prefix), else with leading folders dropped one by one, else an
    absolute scene_id as it is. SceneError naming the paths tried when none exists."""
    text = str(scene_id)
    rel = text[len(DEFAULT_SCENE_PATH_PREFIX):] if text.startswith(DEFAULT_SCENE_PATH_PREFIX) \
        else text
    parts = [p for p in Path(rel).parts if p not in ("/", "\\") and not p.endswith(":\\")]
    candidates = []
    if scenes_dir is not None:
        candidates += [Path(scenes_dir).joinpath(*parts[k:]) for k in range(len(parts))]
    if Path(text).is_absolute():
        candidates.append(Path(text))
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    tried = ", ".join(str(c) for c in candidates[:4]) or "(no scenes_dir given)"
    raise SceneError(text, f"scene file not found (tried {tried}); pass the folder that holds "
                     "the dataset's scenes as --scenes-dir (habitat's scenes_dir)")


def _float_list(value, n: int, what: str) -> list[float]:
    try:
        out = [float(v) for v in value]
    except (TypeError, ValueError):
        out = []
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise ValueError(f"{what} must be {n} finite numbers, got {value!r}")
    return out


# --------------------------------------------------------------------------------------------
# export

@dataclass(frozen=True)
class ExportReport:
    """What ``export_habitat`` wrote.

    split_files: {split: stub file}. content_files: {split: {habitat scene name: file}}.
    scenes: {our scene_id: habitat scene_id}. written_scenes: {our scene_id: y-up .glb written
    to scenes_out}. warnings: scenes habitat cannot load as they are, stale content files.
    """

    out_dir: Path
    episodes: int
    split_files: dict
    content_files: dict
    scenes: dict
    written_scenes: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)

    def summary_lines(self) -> list[str]:
        lines = [f"wrote {self.episodes} episodes of {len(self.scenes)} scene(s) to "
                 f"{self.out_dir} (habitat PointNav-v1)"]
        for split, stub in self.split_files.items():
            lines.append(f"  split {split}: {stub} + {len(self.content_files[split])} "
                         f"content file(s)")
        for scene_id, path in self.written_scenes.items():
            lines.append(f"  scene {scene_id}: wrote y-up {path}")
        lines += [f"warning: {w}" for w in self.warnings]
        return lines


def _source_up_axis(source: Path) -> str:
    from ..scenes.meshes import _read_triangles, detect_up_axis

    vertices, faces = _read_triangles(source, str(source))
    return detect_up_axis(vertices, faces)


def _scene_file(source: str) -> Path | None:
    """The file of a source as ``scene_source`` found it (None for a procedural scene)."""
    return None if source.startswith("procedural:") else Path(source)


def _needs_conversion(source: str) -> tuple[bool, str]:
    """(True, why) when habitat cannot load the scene's own file (``source``, as
    ``scene_source`` found it) in our frame."""
    if source.startswith("procedural:"):
        return True, "a procedural scene has no mesh file"
    path = _scene_file(source)
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return True, "a ROS map has no mesh file"
    if suffix not in (".glb", ".gltf"):
        return True, f"habitat reads glTF scenes as y-up; {path.name} is {suffix}"
    if not path.is_file():
        return False, f"{path} not found: its up axis could not be checked (it must be y-up)"
    if _source_up_axis(path) != "y":
        return True, f"{path.name} is z-up; habitat reads glTF as y-up"
    return False, ""


def _write_y_up_glb(scene, path: Path) -> None:
    import trimesh

    mesh = trimesh.Trimesh(vertices=z_up_to_habitat(scene.vertices), faces=scene.faces,
                           process=False)
    atomic_write_bytes(path, mesh.export(file_type="glb"))


def _habitat_episode(e, habitat_scene_id: str, sha256: str, goal_radius: float) -> dict:
    floor = float(e.start_position[2])
    target = np.asarray(e.target_position, dtype=np.float64)
    goal = np.array([target[0], target[1], floor])
    info = {
        "geodesic_distance": e.geodesic_distance,
        "euclidean_distance": e.euclidean_distance,
        "geodesic_ratio": e.geodesic_ratio,
        "target_height": float(target[2] - floor),
        "target_position": z_up_to_habitat(target).tolist(),
        "inspection_goal": z_up_to_habitat(e.inspection_goal).tolist(),
        "inspection_path_length": e.inspection_path_length,
        "navigation_path_length": e.navigation_path_length,
        "navigation_visible_length": e.navigation_visible_length,
        "visible_cell_count": e.visible_cell_count,
        "seed": e.seed,
        "start_yaw": e.start_yaw,
        "split": e.split,
        "sos_scene_id": e.scene_id,
        "scene_sha256": sha256,
        MARKER: "1",
    }
    return {
        "episode_id": e.episode_id,
        "scene_id": habitat_scene_id,
        "start_position": z_up_to_habitat(e.start_position).tolist(),
        "start_rotation": yaw_to_habitat_rotation(e.start_yaw),
        "goals": [{"position": z_up_to_habitat(goal).tolist(), "radius": float(goal_radius)}],
        "info": info,
    }


def _check_name(name: str, what: str) -> None:
    if not name or name in (".", "..") or any(c in name for c in "/\\\0"):
        raise SosBenchError(f"{what} {name!r} cannot be used as a file name")


def export_habitat(episodes_path, out_dir, *, scenes_dir=None, scenes_out=None,
                   scene_prefix: str = "", goal_radius: float = GOAL_RADIUS) -> ExportReport:
    """Write the episode file or folder ``episodes_path`` as a habitat-lab PointNav-v1 dataset in ``out_dir``.

    scenes_dir: where to look for file scenes that moved since generation.
    scenes_out: a folder to write y-up .glb copies of the scenes habitat cannot load as they are
        (procedural scenes, ROS maps, z-up or non-glTF meshes), named ``{scene_id}.glb``; y-up
        .glb/.gltf scenes are referenced by their own file name. Without it those scenes are
        listed in the report's warnings.
    scene_prefix: prepended to every habitat scene_id (e.g. ``"gibson/"``), to match the layout
        below habitat's scenes_dir.
    """
    from ..episodes import read_episodes
    from ..episodes.io import episodes_sha256
    from ..episodes.resolve import load_episode_scene, scene_source

    episodes_path, out_dir = Path(episodes_path), Path(out_dir)
    episodes, meta = read_episodes(episodes_path)
    if not episodes:
        raise SosBenchError(f"{episodes_path}: has no episodes to export")
    if not goal_radius > 0:
        raise SosBenchError(f"goal radius must be > 0, got {goal_radius!r}")
    used = sorted({e.scene_id for e in episodes})
    habitat_ids, written, warnings = {}, {}, []
    for scene_id in used:
        source = scene_source(meta, scene_id, scenes_dir=scenes_dir)
        convert, why = _needs_conversion(source)
        name = Path(source).name
        if convert:
            name = f"{scene_id}.glb"
            if scenes_out is not None:
                target = Path(scenes_out) / name
                own = _scene_file(source)
                if own is not None and own.exists() and own.resolve() == target.resolve():
                    raise SosBenchError(f"{target}: would overwrite the scene's own file; "
                                        "choose another scenes_out folder")
                _write_y_up_glb(load_episode_scene(meta, scene_id, scenes_dir=scenes_dir),
                                target)
                written[scene_id] = target
            else:
                warnings.append(f"scene {scene_id}: {why}; habitat cannot load it as it is: "
                                f"export with a scenes_out folder (--scenes-out) to write {name}")
        elif why:
            warnings.append(f"scene {scene_id}: {why}")
        habitat_ids[scene_id] = scene_prefix + name

    names = {}
    for scene_id, hid in habitat_ids.items():
        name = os.path.splitext(os.path.basename(hid))[0]
        if name in names:
            raise SosBenchError(f"scenes {names[name]!r} and {scene_id!r} would share the habitat "
                                f"content file {name}.json.gz; rename one of the scene files")
        names[name] = scene_id

    splits: dict[str, dict[str, list]] = {}
    for e in episodes:
        hid = habitat_ids[e.scene_id]
        name = os.path.splitext(os.path.basename(hid))[0]
        splits.setdefault(e.split, {}).setdefault(name, []).append(
            _habitat_episode(e, hid, meta.scenes[e.scene_id]["sha256"], goal_radius))

    stub_meta = meta.to_dict()
    stub_meta.update({"format": FORMAT, "exported_from": episodes_path.name,
                      "episodes_sha256": episodes_sha256(episodes_path), "exporter": __version__,
                      "habitat_scene_ids": habitat_ids})
    split_files, content_files = {}, {}
    for split in sorted(splits):
        _check_name(split, "split name")
        content = out_dir / split / "content"
        content_files[split] = {}
        for name in sorted(splits[split]):
            _check_name(name, "scene name")
            path = content / f"{name}.json.gz"
            write_json_gz(path, {"episodes": splits[split][name]})
            content_files[split][name] = path
        stale = sorted(p.name for p in content.glob("*.json.gz")
                       if p.name[: -len(".json.gz")] not in splits[split])
        if stale:
            warnings.append(f"{content} also holds {', '.join(stale)} from elsewhere; habitat-lab "
                            "loads every file there: remove them")
        stub = out_dir / split / f"{split}.json.gz"
        write_json_gz(stub, {"episodes": [], "sos_bench": stub_meta})
        split_files[split] = stub
    return ExportReport(out_dir=out_dir, episodes=len(episodes), split_files=split_files,
                        content_files=content_files, scenes=habitat_ids, written_scenes=written,
                        warnings=warnings)


# --------------------------------------------------------------------------------------------
# import

@dataclass(frozen=True)
class ImportReport:
    """What ``import_habitat`` did.

    dropped: {rule: [episode ids]} for the rules of DROP_RULES (rows not written).
    flagged: {rule: [episode ids]} for FLAG_RULES (rows written, with their ground truth).
    target_heights: how many heights came from our exporter's info ("info"), the
    ``target_height`` argument ("fixed") or the seeded draw ("drawn").
    """

    dataset: Path
    out: Path
    episodes_read: int
    episodes_written: int
    dropped: dict
    flagged: dict
    scenes: dict
    spec_from_file: bool
    target_heights: dict

    def summary_lines(self, max_ids: int = 20) -> list[str]:
        lines = [f"wrote {self.out}: {self.episodes_written} of {self.episodes_read} episodes "
                 f"from {len(self.scenes)} scene(s)"]
        for title, groups in (("dropped (no ground truth)", self.dropped),
                              ("kept, but reported", self.flagged)):
            for rule, ids in groups.items():
                if ids:
                    shown = ", ".join(ids[:max_ids]) + (f", ... ({len(ids) - max_ids} more)"
                                                        if len(ids) > max_ids else "")
                    lines.append(f"  {title}: {rule} {len(ids)}: {shown}")
        return lines

    def to_dict(self) -> dict:
        return {"dataset": str(self.dataset), "out": str(self.out),
                "episodes_read": self.episodes_read, "episodes_written": self.episodes_written,
                "dropped": self.dropped, "flagged": self.flagged, "scenes": self.scenes,
                "spec_from_file": self.spec_from_file, "target_heights": self.target_heights}


class _SceneData:
    def __init__(self, path: Path, spec: Spec):
        from ..context import SceneContext

        context = SceneContext.load(str(path), spec)
        self.scene, self.grid, self.caster = context.scene, context.grid, context.caster
        rows, cols = np.nonzero(self.grid.free)
        self.free_centres = self.grid.cell_centers(rows, cols)


def _snap_start(data: _SceneData, xy: np.ndarray, snap: float) -> tuple[np.ndarray | None, bool]:
    """(start, snapped): xy itself when inside the navigable grid, else the nearest free cell
    centre within ``snap`` m, else (None, False)."""
    from ..freespace import segment_is_free

    if segment_is_free(data.grid, xy, xy):
        return xy, False
    d = np.hypot(*(data.free_centres - xy).T)
    k = int(np.argmin(d))
    if d[k] <= snap + 1e-9:
        return data.free_centres[k].copy(), True
    return None, False


def import_habitat(dataset_path, scenes_dir, out_path, *, seed: int = 0,
                   target_height: float | None = None, split: str | None = None,
                   params=None, spec: Spec | None = None, start_snap: float = START_SNAP,
                   floor_tolerance: float = FLOOR_TOLERANCE) -> ImportReport:
    """Read a habitat PointNav dataset, compute our ground truth, write a schema-v1 episode file.

    dataset_path: a split file ``{split}.json.gz`` (its ``content/`` files when present, as
        habitat-lab reads them) or a file with the episodes inline.
    scenes_dir: habitat's scenes_dir (scene_ids resolve below it, see resolve_habitat_scene).
        Scenes load with the detected up axis and floor (Habitat/Gibson/HM3D .glb are y-up).
    Target T = the goal's floor point at a height above the floor taken from the episode's info
    when the file was written by export_habitat, else ``target_height``, else drawn uniformly in
    [spec.target_height_min, spec.target_height_max] from ``default_rng(seed_k)``, seed_k from
    ``SeedSequence(seed).spawn(n_episodes)[k]`` (k in file order; the seed column stores it).
    The start yaw is the heading of start_rotation. params (SamplingParameters) gives the
    distance and ratio bounds that are reported; spec defaults to the one the file's
    ``sos_bench`` metadata records, else DEFAULT_SPEC.
    Rows breaking a rule of DROP_RULES are dropped, those breaking FLAG_RULES kept; both are
    listed in the report. Raises SosBenchError when no row is left.
    """
    from ..episodes import EpisodeSetMetadata, write_episodes
    from ..episodes.sampling import SamplingParameters, episode_from_ground_truth
    from ..geodesics import PointNotFreeError
    from ..groundtruth import ground_truth

    dataset_path, out_path = Path(dataset_path), Path(out_path)
    params = params or SamplingParameters()
    raw_episodes, top = read_habitat_dataset(dataset_path)
    ours_meta = top.get("sos_bench") if isinstance(top.get("sos_bench"), dict) else None
    spec_from_file = spec is None and ours_meta is not None and isinstance(
        ours_meta.get("spec"), dict)
    if spec is None:
        try:
            spec = Spec.from_dict(dict(ours_meta["spec"])) if spec_from_file else DEFAULT_SPEC
        except (TypeError, ValueError) as err:
            raise HabitatFormatError(f"{dataset_path}: bad sos_bench spec ({err})") from None
    if target_height is not None and not (math.isfinite(target_height) and target_height > 0):
        raise SosBenchError(f"target height must be a positive number of metres, got "
                            f"{target_height!r}")
    default_split = split or _split_name(dataset_path)
    seeds = spawn_seeds(seed, len(raw_episodes))

    scenes: dict[str, _SceneData] = {}      # resolved path -> data
    scene_ids: dict[str, str] = {}          # our scene_id -> resolved path
    dropped = {rule: [] for rule in DROP_RULES}
    flagged = {rule: [] for rule in FLAG_RULES}
    heights = {"info": 0, "fixed": 0, "drawn": 0}
    rows, seen = [], set()
    for k, (file, raw) in enumerate(raw_episodes):
        where = f"{file}: episode {k}"
        try:
            if not isinstance(raw, dict):
                raise ValueError("is not a JSON object")
            habitat_id = str(raw["episode_id"])
            where = f"{file}: episode_id {habitat_id!r}"
            start_h = _float_list(raw["start_position"], 3, "start_position")
            rotation = _float_list(raw.get("start_rotation", [0.0, 0.0, 0.0, 1.0]), 4,
                                   "start_rotation")
            goals = raw["goals"]
            if not isinstance(goals, list) or not goals or not isinstance(goals[0], dict):
                raise ValueError("goals must be a non-empty list of {position, radius}")
            goal_h = _float_list(goals[0]["position"], 3, "goals[0].position")
            info = raw.get("info") or {}
            if not isinstance(info, dict):
                raise ValueError("info must be a JSON object")
            habitat_scene = raw["scene_id"]
            yaw = habitat_rotation_to_yaw(rotation)
        except KeyError as err:
            raise HabitatFormatError(f"{where}: lacks the field {err.args[0]!r}") from None
        except (TypeError, ValueError) as err:
            raise HabitatFormatError(f"{where}: {err}") from None

        path = resolve_habitat_scene(habitat_scene, scenes_dir)
        key = str(path)
        if key not in scenes:
            scenes[key] = _SceneData(path, spec)
            sid = scenes[key].scene.scene_id
            if sid in scene_ids and scene_ids[sid] != key:
                raise SosBenchError(f"scene id {sid!r} comes from two scenes ({scene_ids[sid]} "
                                    f"and {key}); scene ids (file names without extension) "
                                    "must be unique within an episode set")
            scene_ids[sid] = key
        data = scenes[key]
        grid, floor = data.grid, data.grid.floor_height
        ours = info.get(MARKER) is not None
        episode_id = habitat_id if ours else f"{data.scene.scene_id}:{habitat_id}"

        if episode_id in seen:
            dropped["duplicate_id"].append(episode_id)
            continue
        seen.add(episode_id)
        if abs(start_h[1] - floor) > floor_tolerance or abs(goal_h[1] - floor) > floor_tolerance:
            dropped["other_floor"].append(episode_id)
            continue
        start_xy, snapped = _snap_start(data, habitat_to_z_up(start_h)[:2], start_snap)
        if start_xy is None:
            dropped["start_not_navigable"].append(episode_id)
            continue
        if snapped:
            flagged["start_snapped"].append(episode_id)
        target_xy = habitat_to_z_up(goal_h)[:2]
        euclid = float(np.hypot(*(target_xy - start_xy)))
        if euclid == 0.0:
            dropped["zero_distance"].append(episode_id)
            continue

        if ours and "target_height" in info:
            height, source = float(info["target_height"]), "info"
        elif target_height is not None:
            height, source = float(target_height), "fixed"
        else:
            rng = np.random.default_rng(seeds[k])
            height = float(rng.uniform(spec.target_height_min, spec.target_height_max))
            source = "drawn"
        episode_seed = int(info["seed"]) if ours and "seed" in info else seeds[k]
        target = np.array([target_xy[0], target_xy[1], floor + height])

        try:
            gt = ground_truth(grid, data.caster, start_xy, target, spec)
        except PointNotFreeError:  # T's floor point on the border of a blocked cell
            dropped["target_unreachable"].append(episode_id)
            continue
        if gt.navigation is None:
            dropped["target_unreachable"].append(episode_id)
            continue
        if gt.inspection is None:
            dropped["no_goal"].append(episode_id)
            continue
        if not math.isfinite(gt.navigation_visible_length):
            dropped["never_visible"].append(episode_id)
            continue
        heights[source] += 1
        if not grid.is_free(target_xy[None])[0]:
            flagged["target_not_navigable"].append(episode_id)
        if not params.min_distance <= euclid <= params.max_distance:
            flagged["distance"].append(episode_id)
        ratio = gt.navigation.length / euclid
        if not params.min_ratio <= ratio <= params.max_ratio:
            flagged["ratio"].append(episode_id)
        (r,), (c,) = grid.world_to_cell(start_xy[None])
        if gt.goal_set[r, c]:
            flagged["visible_at_start"].append(episode_id)
        row_split = str(info["split"]) if ours and info.get("split") and split is None \
            else default_split
        rows.append(episode_from_ground_truth(
            gt, episode_id=episode_id, scene_id=data.scene.scene_id, split=row_split,
            start_xy=start_xy, start_yaw=yaw, target=target, floor_height=floor,
            seed=episode_seed))

    if not rows:
        counts = ", ".join(f"{rule} {len(ids)}" for rule, ids in dropped.items() if ids)
        raise SosBenchError(f"{dataset_path}: none of its {len(raw_episodes)} episodes could be "
                            f"imported (dropped: {counts or 'none read'})")
    used = {e.scene_id for e in rows}
    meta_scenes = {sid: {"source": scene_ids[sid], "sha256": scenes[scene_ids[sid]].scene.sha256}
                   for sid in sorted(used)}
    generator = {
        "imported_from": str(dataset_path),
        "format": FORMAT,
        "seed": seed,
        "split": default_split,
        "target_height": target_height,
        "target_heights": heights,
        "sampling": params.to_dict(),
        "import": {"read": len(raw_episodes), "written": len(rows),
                   "dropped": {r: len(v) for r, v in dropped.items()},
                   "flagged": {r: len(v) for r, v in flagged.items()}},
    }
    if ours_meta is not None and isinstance(ours_meta.get("generator"), dict):
        generator["exported_generator"] = ours_meta["generator"]
    write_episodes(out_path, rows, EpisodeSetMetadata(spec=spec, generator=generator,
                                                      scenes=meta_scenes))
    return ImportReport(dataset=dataset_path, out=out_path, episodes_read=len(raw_episodes),
                        episodes_written=len(rows), dropped=dropped, flagged=flagged,
                        scenes={sid: scene_ids[sid] for sid in sorted(scene_ids)},
                        spec_from_file=spec_from_file, target_heights=heights)
