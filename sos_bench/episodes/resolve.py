"""Finding the scene an episode set was generated on, and checking it is the same one."""

from __future__ import annotations

from pathlib import Path

from ..errors import SceneError
from .schema import EpisodeSetMetadata


def scene_source(metadata: EpisodeSetMetadata, scene_id: str, *, scenes_dir=None) -> str:
    """The SCENE argument that loads ``scene_id`` here: its recorded source, found again.

    A recorded file path that does not exist here is looked up below ``scenes_dir`` (the file
    name is kept; for dataset recipes, the path below the recipe's scenes root), else, for the
    episodes of a dataset recipe (which record the path below its scenes root, portable across
    machines), below that recipe's scenes root on this machine (``recipe_scenes_root``).
    """
    from ..datasets import recipe_scenes_root

    if scene_id not in metadata.scenes:
        raise SceneError(scene_id, "not listed in the episode file's metadata; known scenes: "
                         + ", ".join(sorted(metadata.scenes)[:10]))
    source = metadata.scenes[scene_id]["source"]
    if source.startswith("procedural:") or Path(source).exists():
        return source
    root = Path(scenes_dir) if scenes_dir else recipe_scenes_root(
        metadata.generator.get("dataset"))
    if root is None:
        return source
    candidates = [root / source, root / Path(source).name]
    parts = Path(source).parts
    for k in range(1, len(parts)):
        candidates.append(root.joinpath(*parts[k:]))
    return next((str(c) for c in candidates if c.exists()), source)


def load_episode_scene(metadata: EpisodeSetMetadata, scene_id: str, *, scenes_dir=None,
                       check_sha256: bool = True):
    """The Scene of ``scene_id`` as recorded in the metadata (source, sha256), loaded from
    ``scene_source`` (which says where it is looked for)."""
    from ..scenes import load_scene

    source = scene_source(metadata, scene_id, scenes_dir=scenes_dir)
    entry = metadata.scenes[scene_id]
    scene = load_scene(source, spec=metadata.spec)
    if check_sha256 and scene.sha256 != entry["sha256"]:
        raise SceneError(source, f"its sha256 {scene.sha256[:12]}... differs from the one the "
                         f"episodes were generated on ({entry['sha256'][:12]}...): the scene "
                         "file changed; regenerate the episodes or restore the file")
    return scene
