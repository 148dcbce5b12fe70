"""Export: an episode file as a habitat-lab PointNav-v1 dataset (``export_habitat``).

Episodes. ``episode_id`` is ours; ``scene_id`` is the scene's file name (``scene_prefix`` in
front), relative to habitat's ``scenes_dir``; ``start_position`` is S on the floor;
``goals`` is one goal at T's floor point (the point below the 3D target), radius 0.2 m
(habitat's PointNav success distance); ``info`` holds ``geodesic_distance`` (our navigation
path length S -> T's floor point, habitat's meaning) and our ground truth: ``target_height``,
``target_position`` and ``inspection_goal`` (habitat frame), ``inspection_path_length``,
``navigation_path_length``, ``navigation_visible_length``, ``visible_cell_count``,
``euclidean_distance``, ``geodesic_ratio``, ``seed``, ``start_yaw``, ``split``,
``sos_scene_id``, ``scene_sha256`` and ``sos_bench_schema_version``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ... import __version__
from ...episodes import Episode, read_episodes
from ...episodes.resolve import inside_roots, load_episode_scene, outside_roots_error, scene_roots
from ...errors import SosBenchError
from ...grid import compute_grid
from ...scenes import is_procedural_source
from ...scenes.meshes import detect_up_axis, read_mesh_triangles
from ...surface import POINT
from .files import FORMAT, MARKER, write_json_gz
from .frames import yaw_to_habitat_rotation, z_up_to_habitat
from .glb import write_y_up_glb

__all__ = ["GOAL_RADIUS", "ExportReport", "export_habitat"]

GOAL_RADIUS = 0.2
"""m: radius written on each goal (habitat's DD-PPO PointNav success distance)."""


@dataclass(frozen=True)
class ExportReport:
    """What ``export_habitat`` wrote.

    split_files: {split: stub file}. content_files: {split: {habitat scene name: file}}.
    scenes: {our scene_id: habitat scene_id}. written_scenes: {our scene_id: y-up .glb written
    to scenes_out}. warnings: scenes habitat cannot load as they are, stale content files.
    """

    out_dir: Path
    episodes: int
    split_files: dict[str, Path]
    content_files: dict[str, dict[str, Path]]
    scenes: dict[str, str]
    written_scenes: dict[str, Path] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def summary_lines(self) -> list[str]:
        lines = [
            f"wrote {self.episodes} episodes of {len(self.scenes)} scene(s) to "
            f"{self.out_dir} (habitat PointNav-v1)"
        ]
        for split, stub in self.split_files.items():
            lines.append(
                f"  split {split}: {stub} + {len(self.content_files[split])} content file(s)"
            )
        for scene_id, path in self.written_scenes.items():
            lines.append(f"  scene {scene_id}: wrote y-up {path}")
        lines += [f"warning: {w}" for w in self.warnings]
        return lines


def _source_up_axis(source: Path) -> str:
    vertices, faces = read_mesh_triangles(source, str(source))
    return detect_up_axis(vertices, faces)


def _scene_file(
    source: str, scenes_dir: str | Path | None, roots: Sequence[Path] | None = None
) -> Path | None:
    """The scene's file (as ``episodes.resolve``), None for a procedural scene; with
    ``roots``, one outside them is refused (SceneError) before it is read."""
    if is_procedural_source(source):
        return None
    path = Path(source)
    found = path
    if not path.exists() and scenes_dir:
        parts = path.parts
        own = [] if path.is_absolute() else [Path(scenes_dir) / path]  # below a scene root
        for candidate in (
            own
            + [Path(scenes_dir) / path.name]
            + [Path(scenes_dir).joinpath(*parts[k:]) for k in range(1, len(parts))]
        ):
            if candidate.exists():
                found = candidate
                break
    if roots is not None and found.exists() and not inside_roots(found, roots):
        raise outside_roots_error(source, roots)
    return found


def _needs_conversion(
    source: str, scenes_dir: str | Path | None, roots: Sequence[Path] | None = None
) -> tuple[bool, str]:
    """(True, why) when habitat cannot load the scene's own file in our frame."""
    path = _scene_file(source, scenes_dir, roots)
    if path is None:
        return True, "a procedural scene has no mesh file"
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


def _habitat_episode(e: Episode, habitat_scene_id: str, sha256: str, goal_radius: float) -> dict:
    floor = float(e.start_position[2])
    target = np.asarray(e.target_position, dtype=np.float64)
    # a surface target's goal is its approach point (the navigation path's end, in front of its
    # face; docs/spec.md section 16), a point target's its floor position
    goal_xy = target[:2] if e.target_kind == POINT else np.asarray(e.navigation_path)[-1]
    goal = np.array([goal_xy[0], goal_xy[1], floor])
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
    if e.target_kind != POINT:
        info["target_kind"] = e.target_kind
        info["target_normal"] = z_up_to_habitat(e.target_normal).tolist()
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


def export_habitat(
    episodes_path: str | Path,
    out_dir: str | Path,
    *,
    scenes_dir: str | Path | None = None,
    scenes_out: str | Path | None = None,
    scene_prefix: str = "",
    goal_radius: float = GOAL_RADIUS,
) -> ExportReport:
    """Write the episode file or folder ``episodes_path`` as a habitat-lab PointNav-v1 dataset
    in ``out_dir``.

    scenes_dir: where to look for file scenes that moved since generation.
    scenes_out: a folder to write y-up .glb copies of the scenes habitat cannot load as they are
        (procedural scenes, ROS maps, z-up or non-glTF meshes), named ``{scene_id}.glb``; y-up
        .glb/.gltf scenes are referenced by their own file name. Without it those scenes are
        listed in the report's warnings. The copies' float32 vertices are rounded so that they
        rasterise to the scene's own grid under the file's spec (``glb.grid_safe_float32``).
    scene_prefix: prepended to every habitat scene_id (e.g. ``"gibson/"``), to match the layout
        below habitat's scenes_dir.
    """
    from ...datasets import recipe_scenes_root
    from ...episodes.io import episodes_sha256

    episodes_path, out_dir = Path(episodes_path), Path(out_dir)
    episodes, meta = read_episodes(episodes_path)
    dataset = meta.generator.get("dataset")
    roots = scene_roots(episodes_path=episodes_path, scenes_dir=scenes_dir, dataset=dataset)
    lookup = scenes_dir or recipe_scenes_root(dataset)  # where a portable source lies
    if not episodes:
        raise SosBenchError(f"{episodes_path}: has no episodes to export")
    if not goal_radius > 0:
        raise SosBenchError(f"goal radius must be > 0, got {goal_radius!r}")
    used = sorted({e.scene_id for e in episodes})
    habitat_ids: dict[str, str] = {}
    written: dict[str, Path] = {}
    warnings: list[str] = []
    for scene_id in used:
        source = meta.scenes[scene_id]["source"]
        convert, why = _needs_conversion(source, lookup, roots)
        name = Path(source).name
        if convert:
            name = f"{scene_id}.glb"
            if scenes_out is not None:
                target = Path(scenes_out) / name
                own = _scene_file(source, lookup, roots)
                if own is not None and own.exists() and own.resolve() == target.resolve():
                    raise SosBenchError(
                        f"{target}: would overwrite the scene's own file; "
                        "choose another scenes_out folder"
                    )
                scene = load_episode_scene(
                    meta, scene_id, scenes_dir=scenes_dir, episodes_path=episodes_path
                )
                write_y_up_glb(scene, target, compute_grid(scene, meta.spec), meta.spec)
                written[scene_id] = target
            else:
                warnings.append(
                    f"scene {scene_id}: {why}; habitat cannot load it as it is: "
                    f"export with a scenes_out folder (--scenes-out) to write {name}"
                )
        elif why:
            warnings.append(f"scene {scene_id}: {why}")
        habitat_ids[scene_id] = scene_prefix + name

    names: dict[str, str] = {}
    for scene_id, hid in habitat_ids.items():
        name = os.path.splitext(os.path.basename(hid))[0]
        if name in names:
            raise SosBenchError(
                f"scenes {names[name]!r} and {scene_id!r} would share the habitat "
                f"content file {name}.json.gz; rename one of the scene files"
            )
        names[name] = scene_id

    splits: dict[str, dict[str, list]] = {}
    for e in episodes:
        hid = habitat_ids[e.scene_id]
        name = os.path.splitext(os.path.basename(hid))[0]
        splits.setdefault(e.split, {}).setdefault(name, []).append(
            _habitat_episode(e, hid, meta.scenes[e.scene_id]["sha256"], goal_radius)
        )

    stub_meta = meta.to_dict()
    stub_meta.update(
        {
            "format": FORMAT,
            "exported_from": Path(episodes_path).name,
            "episodes_sha256": episodes_sha256(episodes_path),
            "exporter": __version__,
            "habitat_scene_ids": habitat_ids,
        }
    )
    split_files: dict[str, Path] = {}
    content_files: dict[str, dict[str, Path]] = {}
    for split in sorted(splits):
        _check_name(split, "split name")
        content = out_dir / split / "content"
        content_files[split] = {}
        for name in sorted(splits[split]):
            _check_name(name, "scene name")
            path = content / f"{name}.json.gz"
            write_json_gz(path, {"episodes": splits[split][name]})
            content_files[split][name] = path
        stale = sorted(
            p.name
            for p in content.glob("*.json.gz")
            if p.name[: -len(".json.gz")] not in splits[split]
        )
        if stale:
            warnings.append(
                f"{content} also holds {', '.join(stale)} from elsewhere; habitat-lab "
                "loads every file there: remove them"
            )
        stub = out_dir / split / f"{split}.json.gz"
        write_json_gz(stub, {"episodes": [], "sos_bench": stub_meta})
        split_files[split] = stub
    return ExportReport(
        out_dir=out_dir,
        episodes=len(episodes),
        split_files=split_files,
        content_files=content_files,
        scenes=habitat_ids,
        written_scenes=written,
        warnings=warnings,
    )
