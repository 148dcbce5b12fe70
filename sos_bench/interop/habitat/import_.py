"""Import: a habitat-lab PointNav dataset as an episode file with our ground truth
(``import_habitat``; schema v1, or v2 where it holds surface targets that our exporter wrote)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...context import SceneContext
from ...episodes import Episode, EpisodeSetMetadata, write_episodes
from ...episodes.sampling import SamplingParameters, episode_from_ground_truth
from ...errors import SosBenchError
from ...freespace import segment_is_free
from ...geodesics import PointNotFreeError
from ...groundtruth import ground_truth
from ...seeds import spawn_seeds
from ...spec import DEFAULT_SPEC, Spec
from ...surface import POINT, SURFACE, approach_point
from .files import FORMAT, MARKER, HabitatFormatError, read_habitat_dataset, resolve_habitat_scene
from .frames import habitat_rotation_to_yaw, habitat_to_z_up

__all__ = [
    "DROP_RULES",
    "FLAG_RULES",
    "FLOOR_TOLERANCE",
    "START_SNAP",
    "ImportReport",
    "import_habitat",
]

START_SNAP = 0.1
"""m: an imported start outside the navigable grid moves to the nearest free cell centre
within this distance; farther starts are dropped."""
FLOOR_TOLERANCE = 0.5
"""m: an imported start or goal whose height differs more from the scene's floor is on another
storey (habitat's generator's same-floor limit) and is dropped."""

DROP_RULES = (
    "duplicate_id",
    "other_floor",
    "start_not_navigable",
    "zero_distance",
    "target_unreachable",
    "no_goal",
    "never_visible",
)
"""Import rules whose breach leaves no ground truth (or a non-finite column): row dropped."""
FLAG_RULES = ("start_snapped", "target_not_navigable", "distance", "ratio", "visible_at_start")
"""Import rules that are only reported: the row is kept with its ground truth."""


def _split_name(path: Path) -> str:
    name = path.name
    for suffix in (".json.gz", ".json"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return path.stem


def _float_list(value: Any, n: int, what: str) -> list[float]:
    try:
        out = [float(v) for v in value]
    except (TypeError, ValueError):
        out = []
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise ValueError(f"{what} must be {n} finite numbers, got {value!r}")
    return out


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
    dropped: dict[str, list[str]]
    flagged: dict[str, list[str]]
    scenes: dict[str, str]
    spec_from_file: bool
    target_heights: dict[str, int]

    def summary_lines(self, max_ids: int = 20) -> list[str]:
        lines = [
            f"wrote {self.out}: {self.episodes_written} of {self.episodes_read} episodes "
            f"from {len(self.scenes)} scene(s)"
        ]
        for title, groups in (
            ("dropped (no ground truth)", self.dropped),
            ("kept, but reported", self.flagged),
        ):
            for rule, ids in groups.items():
                if ids:
                    shown = ", ".join(ids[:max_ids]) + (
                        f", ... ({len(ids) - max_ids} more)" if len(ids) > max_ids else ""
                    )
                    lines.append(f"  {title}: {rule} {len(ids)}: {shown}")
        return lines

    def to_dict(self) -> dict:
        return {
            "dataset": str(self.dataset),
            "out": str(self.out),
            "episodes_read": self.episodes_read,
            "episodes_written": self.episodes_written,
            "dropped": self.dropped,
            "flagged": self.flagged,
            "scenes": self.scenes,
            "spec_from_file": self.spec_from_file,
            "target_heights": self.target_heights,
        }


class _SceneData:
    def __init__(self, path: Path, spec: Spec) -> None:
        context = SceneContext.load(str(path), spec)
        self.scene, self.grid, self.caster = context.scene, context.grid, context.caster
        rows, cols = np.nonzero(self.grid.free)
        self.free_centres = self.grid.cell_centers(rows, cols)


def _snap_start(data: _SceneData, xy: np.ndarray, snap: float) -> tuple[np.ndarray | None, bool]:
    """(start, snapped): xy itself when inside the navigable grid, else the nearest free cell
    centre within ``snap`` m, else (None, False)."""
    if segment_is_free(data.grid, xy, xy):
        return xy, False
    d = np.hypot(*(data.free_centres - xy).T)
    k = int(np.argmin(d))
    if d[k] <= snap + 1e-9:
        return data.free_centres[k].copy(), True
    return None, False


def import_habitat(
    dataset_path: str | Path,
    scenes_dir: str | Path | None,
    out_path: str | Path,
    *,
    seed: int = 0,
    target_height: float | None = None,
    split: str | None = None,
    params: SamplingParameters | None = None,
    spec: Spec | None = None,
    start_snap: float = START_SNAP,
    floor_tolerance: float = FLOOR_TOLERANCE,
) -> ImportReport:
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
    dataset_path, out_path = Path(dataset_path), Path(out_path)
    params = params or SamplingParameters()
    raw_episodes, top = read_habitat_dataset(dataset_path)
    ours_meta = top.get("sos_bench") if isinstance(top.get("sos_bench"), dict) else None
    file_spec = ours_meta.get("spec") if ours_meta is not None else None
    spec_from_file = spec is None and isinstance(file_spec, dict)
    if spec is None:
        try:
            spec = Spec.from_dict(dict(file_spec)) if isinstance(file_spec, dict) else DEFAULT_SPEC
        except (TypeError, ValueError) as err:
            raise HabitatFormatError(f"{dataset_path}: bad sos_bench spec ({err})") from None
    if target_height is not None and not (math.isfinite(target_height) and target_height > 0):
        raise SosBenchError(
            f"target height must be a positive number of metres, got {target_height!r}"
        )
    default_split = split or _split_name(dataset_path)
    seeds = spawn_seeds(seed, len(raw_episodes))

    scenes: dict[str, _SceneData] = {}  # resolved path -> data
    scene_ids: dict[str, str] = {}  # our scene_id -> resolved path
    dropped: dict[str, list[str]] = {rule: [] for rule in DROP_RULES}
    flagged: dict[str, list[str]] = {rule: [] for rule in FLAG_RULES}
    heights = {"info": 0, "fixed": 0, "drawn": 0}
    rows: list[Episode] = []
    seen: set[str] = set()
    for k, (file, raw) in enumerate(raw_episodes):
        where = f"{file}: episode {k}"
        try:
            if not isinstance(raw, dict):
                raise ValueError("is not a JSON object")
            habitat_id = str(raw["episode_id"])
            where = f"{file}: episode_id {habitat_id!r}"
            start_h = _float_list(raw["start_position"], 3, "start_position")
            rotation = _float_list(
                raw.get("start_rotation", [0.0, 0.0, 0.0, 1.0]), 4, "start_rotation"
            )
            goals = raw["goals"]
            if not isinstance(goals, list) or not goals or not isinstance(goals[0], dict):
                raise ValueError("goals must be a non-empty list of {position, radius}")
            goal_h = _float_list(goals[0]["position"], 3, "goals[0].position")
            info = raw.get("info") or {}
            if not isinstance(info, dict):
                raise ValueError("info must be a JSON object")
            habitat_scene = raw["scene_id"]
            yaw = habitat_rotation_to_yaw(rotation)
            surface_target = None  # (T, n_T) of a surface target our exporter wrote
            if info.get(MARKER) is not None and info.get("target_kind", POINT) != POINT:
                if info["target_kind"] != SURFACE:
                    raise ValueError(
                        f"info.target_kind must be {POINT!r} or {SURFACE!r}, "
                        f"got {info['target_kind']!r}"
                    )
                surface_target = (
                    habitat_to_z_up(_float_list(info["target_position"], 3, "target_position")),
                    habitat_to_z_up(_float_list(info["target_normal"], 3, "target_normal")),
                )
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
                raise SosBenchError(
                    f"scene id {sid!r} comes from two scenes ({scene_ids[sid]} "
                    f"and {key}); scene ids (file names without extension) "
                    "must be unique within an episode set"
                )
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
        normal = approach = None
        if surface_target is not None:
            target_xy, normal = surface_target[0][:2], surface_target[1]
            (r,), (c,) = grid.world_to_cell(start_xy[None])
            approach = approach_point(
                grid, surface_target[0], normal, allowed=grid.islands == grid.islands[r, c]
            )
            if approach is None:
                dropped["target_unreachable"].append(episode_id)
                continue
        euclid = float(np.hypot(*((target_xy if approach is None else approach) - start_xy)))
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
            gt = ground_truth(
                grid,
                data.caster,
                start_xy,
                target,
                spec,
                normal=normal,
                navigation_goal_xy=approach,
            )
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
        if not grid.is_free((target_xy if approach is None else approach)[None])[0]:
            flagged["target_not_navigable"].append(episode_id)
        if not params.min_distance <= euclid <= params.max_distance:
            flagged["distance"].append(episode_id)
        ratio = gt.navigation.length / euclid
        if not params.min_ratio <= ratio <= params.max_ratio:
            flagged["ratio"].append(episode_id)
        (r,), (c,) = grid.world_to_cell(start_xy[None])
        if gt.goal_set[r, c]:
            flagged["visible_at_start"].append(episode_id)
        row_split = (
            str(info["split"]) if ours and info.get("split") and split is None else default_split
        )
        rows.append(
            episode_from_ground_truth(
                gt,
                episode_id=episode_id,
                scene_id=data.scene.scene_id,
                split=row_split,
                start_xy=start_xy,
                start_yaw=yaw,
                target=target,
                floor_height=floor,
                seed=episode_seed,
                target_normal=normal,
            )
        )

    if not rows:
        counts = ", ".join(f"{rule} {len(ids)}" for rule, ids in dropped.items() if ids)
        raise SosBenchError(
            f"{dataset_path}: none of its {len(raw_episodes)} episodes could be "
            f"imported (dropped: {counts or 'none read'})"
        )
    used = {e.scene_id for e in rows}
    meta_scenes = {
        sid: {"source": scene_ids[sid], "sha256": scenes[scene_ids[sid]].scene.sha256}
        for sid in sorted(used)
    }
    generator = {
        "imported_from": str(dataset_path),
        "format": FORMAT,
        "seed": seed,
        "split": default_split,
        "target_height": target_height,
        "target_heights": heights,
        "sampling": params.to_dict(),
        "import": {
            "read": len(raw_episodes),
            "written": len(rows),
            "dropped": {r: len(v) for r, v in dropped.items()},
            "flagged": {r: len(v) for r, v in flagged.items()},
        },
    }
    if ours_meta is not None and isinstance(ours_meta.get("generator"), dict):
        generator["exported_generator"] = ours_meta["generator"]
    write_episodes(
        out_path, rows, EpisodeSetMetadata(spec=spec, generator=generator, scenes=meta_scenes)
    )
    return ImportReport(
        dataset=dataset_path,
        out=out_path,
        episodes_read=len(raw_episodes),
        episodes_written=len(rows),
        dropped=dropped,
        flagged=flagged,
        scenes={sid: scene_ids[sid] for sid in sorted(scene_ids)},
        spec_from_file=spec_from_file,
        target_heights=heights,
    )
