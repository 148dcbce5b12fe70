"""Finding the scene an episode set was generated on, and checking it is the same one."""

from __future__ import annotations

from pathlib import Path

from ..errors import SceneError
from .schema import EpisodeSetMetadata


def load_episode_scene(metadata: EpisodeSetMetadata, scene_id: str, *, scenes_dir=None,
                       check_sha256: bool = True):
    """The Scene of ``scene_id`` as recorded in the metadata (source, sha256).

    scenes_dir: a folder to look in for file scenes whose recorded path does not exist here
    (the file name is kept; for dataset recipes, the path below the recipe's scenes root).
    """
    from ..scenes import load_scene

    if scene_id not in metadata.scenes:
        raise SceneError(scene_id, "not listed in the episode file's metadata; known scenes: "
                         + ", ".join(sorted(metadata.scenes)[:10]))
    entry = metadata.scenes[scene_id]
    source = entry["source"]
    if not source.startswith("procedural:") and not Path(source).exists() and scenes_dir:
        candidates = [Path(scenes_dir) / Path(source).name]
        parts = Path(source).parts
        for k in range(1, len(parts)):
            candidates.append(Path(scenes_dir).joinpath(*parts[k:]))
        source = next((str(c) for c in candidates if c.exists()), source)
    scene = load_scene(source, spec=metadata.spec)
    if check_sha256 and scene.sha256 != entry["sha256"]:
        raise SceneError(source, f"its sha256 {scene.sha256[:12]}... differs from the one the "
                         f"episodes were generated on ({entry['sha256'][:12]}...): the scene "
                         "file changed; regenerate the episodes or restore the file")
    return scene
