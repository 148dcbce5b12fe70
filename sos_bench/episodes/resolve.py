"""Finding the scene an episode set was generated on, and checking it is the same one.

An episode file names its scenes' files (``metadata.scenes[id]["source"]``); such a file may
come from anyone, so a source is used only where it lies inside a *scene root*: the folder
holding the episode set, ``--scenes-dir``, ``$SOS_BENCH_SCENES_DIR``, the dataset recipes'
scenes folder (``datasets.shared_scenes_dir``) and the buildings shipped with the package
(``datasets.PACKAGED_SCENES``); procedural scenes are built in and name no file.
Paths are compared after resolving symbolic links and ``..``, and a source outside every root
is refused before anything opens it (a ROS map's image must lie beside or below its YAML:
``scenes.rosmaps``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import SceneError, SchemaError
from .schema import EpisodeSetMetadata

if TYPE_CHECKING:  # the scenes package loads trimesh; resolve imports it when it loads one
    from ..scenes import Scene


def scene_roots(
    *,
    episodes_path: str | Path | None = None,
    scenes_dir: str | Path | None = None,
    dataset: str | None = None,
) -> tuple[Path, ...]:
    """The folders file scenes may come from (module docstring), resolved, without repeats;
    ``dataset``: the recipe the episodes were made from (its scenes root is one too)."""
    from ..datasets import PACKAGED_SCENES, recipe_scenes_root, shared_scenes_dir

    roots = []
    recipe_root = recipe_scenes_root(dataset)
    if recipe_root is not None:
        roots.append(recipe_root)
    if episodes_path is not None:
        roots.append(Path(episodes_path).resolve().parent)
    if scenes_dir:
        roots.append(Path(scenes_dir))
    env = os.environ.get("SOS_BENCH_SCENES_DIR")
    if env:
        roots.append(Path(env))
    roots.append(shared_scenes_dir())
    roots.append(PACKAGED_SCENES)
    return tuple(dict.fromkeys(Path(os.path.realpath(r)) for r in roots))


def inside_roots(path: str | Path, roots: Sequence[Path]) -> bool:
    """Whether ``path`` (symbolic links and ``..`` resolved, nothing opened) lies in a root."""
    real = Path(os.path.realpath(path))
    return any(real == root or real.is_relative_to(root) for root in roots)


def resolve_scene_source(
    source: str, roots: Sequence[Path], scenes_dir: str | Path | None = None
) -> str:
    """The file to load for a recorded scene ``source``: the recorded path, else (when it does
    not exist) the same file name, or path tail, below ``scenes_dir``; only inside ``roots``
    (SceneError otherwise, before anything is opened)."""
    candidates = [Path(source)]
    if scenes_dir:
        parts = Path(source).parts
        if not Path(source).is_absolute():  # a portable source: the path below a scene root
            candidates.append(Path(scenes_dir) / source)
        candidates.append(Path(scenes_dir) / Path(source).name)
        candidates += [Path(scenes_dir).joinpath(*parts[k:]) for k in range(1, len(parts))]
    allowed = [c for c in candidates if inside_roots(c, roots)]
    found = next((c for c in allowed if c.exists()), None)
    if found is not None:
        return str(found)
    if any(c.exists() for c in candidates if c not in allowed):
        raise outside_roots_error(source, roots)
    raise SceneError(
        source,
        "scene file not found inside the scene roots "
        f"({', '.join(str(r) for r in roots)}); pass the folder holding it as "
        "--scenes-dir",
    )


def outside_roots_error(source: str, roots: Sequence[Path]) -> SceneError:
    """The refusal of a scene file outside every scene root."""
    return SceneError(
        str(source),
        "lies outside the scene roots (the episode set's folder, "
        "--scenes-dir, $SOS_BENCH_SCENES_DIR: "
        f"{', '.join(str(r) for r in roots)}) and is not opened; put the scene "
        "below one of them or pass its folder as --scenes-dir",
    )


def load_episode_scene(
    metadata: EpisodeSetMetadata,
    scene_id: str,
    *,
    scenes_dir: str | Path | None = None,
    episodes_path: str | Path | None = None,
    check_sha256: bool = True,
) -> Scene:
    """The Scene of ``scene_id`` as recorded in the metadata (source, sha256).

    scenes_dir: a folder to look in for file scenes whose recorded path does not exist here
    (the file name is kept; for dataset recipes, the path below the recipe's scenes root).
    Without it, the episodes of a dataset recipe (which record the path below its scenes root,
    the same on every machine) are looked up below that recipe's scenes root on this machine.
    episodes_path: the episode file or folder the metadata comes from (its folder is a scene
    root, and errors name it). File scenes load only from inside ``scene_roots``.
    """
    from ..datasets import recipe_scenes_root
    from ..scenes import DEFAULT_CEILING, is_procedural_source, load_scene

    if scene_id not in metadata.scenes:
        raise SceneError(
            scene_id,
            "not listed in the episode file's metadata; known scenes: "
            + ", ".join(sorted(metadata.scenes)[:10]),
        )
    entry = metadata.scenes[scene_id]
    source = entry["source"]
    if not is_procedural_source(source):
        dataset = metadata.generator.get("dataset")
        roots = scene_roots(episodes_path=episodes_path, scenes_dir=scenes_dir, dataset=dataset)
        source = resolve_scene_source(source, roots, scenes_dir or recipe_scenes_root(dataset))
    ceiling = entry.get("ceiling", DEFAULT_CEILING)
    scene = load_scene(source, spec=metadata.spec, ceiling=ceiling)
    if (
        "ceiling" not in entry
        and scene.sha256 != entry["sha256"]
        and scene.source_sha256 == entry["sha256"]
    ):
        # generated before sos-bench added default ceilings (docs/spec.md section 3): the scene
        # as it was then is the one without the ceiling
        scene = load_scene(source, spec=metadata.spec, ceiling="none")
    if check_sha256 and scene.sha256 != entry["sha256"]:
        raise SceneError(
            source,
            f"its sha256 {scene.sha256[:12]}... differs from the one the "
            f"episodes were generated on ({entry['sha256'][:12]}...): the scene "
            "file changed; regenerate the episodes or restore the file",
        )
    if scene.scene_id != scene_id:
        raise SchemaError(
            f"{episodes_path or 'episode set'}: scene_id {scene_id!r}: its source "
            f"{entry['source']} is the scene {scene.scene_id!r}; the metadata's "
            "scenes do not match their files"
        )
    return scene
