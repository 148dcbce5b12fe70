"""Scenes: procedural apartments, mesh files and ROS occupancy maps, all as one ``Scene`` record.

``load_scene(arg)`` accepts the three SCENE forms of every command:
a mesh file path (.glb/.gltf/.obj/.ply), a ROS map YAML path (.yaml/.yml), or ``procedural:SEED``.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import SceneError, did_you_mean
from .scene import Scene

MESH_SUFFIXES = (".glb", ".gltf", ".obj", ".ply")
MAP_SUFFIXES = (".yaml", ".yml")
PROCEDURAL_PREFIX = "procedural:"

__all__ = ["Scene", "load_scene", "MESH_SUFFIXES", "MAP_SUFFIXES"]


def load_scene(arg: str, *, up: str | None = None, floor_height: float | None = None,
               spec=None) -> Scene:
    """Load a SCENE argument. ``up`` ('y'|'z') and ``floor_height`` apply to mesh files only."""
    from ..spec import DEFAULT_SPEC

    spec = spec or DEFAULT_SPEC
    arg = str(arg)
    if arg.startswith(PROCEDURAL_PREFIX):
        seed_text = arg[len(PROCEDURAL_PREFIX):]
        try:
            seed = int(seed_text)
        except ValueError:
            raise SceneError(arg, f"the seed {seed_text!r} is not an integer; "
                             "write procedural:SEED, e.g. procedural:0") from None
        if seed < 0:
            raise SceneError(arg, "the seed must be >= 0")
        from .procedural import procedural_scene

        return procedural_scene(seed)
    path = Path(arg)
    suffix = path.suffix.lower()
    if suffix in MAP_SUFFIXES:
        from .rosmaps import load_ros_map

        return load_ros_map(path, spec=spec)
    if suffix in MESH_SUFFIXES:
        from .meshes import load_mesh

        return load_mesh(path, up=up, floor_height=floor_height)
    if arg.startswith("procedural") or ":" in arg and not path.exists():
        raise SceneError(arg, "unknown scene form; write procedural:SEED, a mesh file "
                         f"({', '.join(MESH_SUFFIXES)}) or a ROS map YAML."
                         + did_you_mean(arg.split(":")[0] + ":", [PROCEDURAL_PREFIX]))
    raise SceneError(arg, f"unsupported file type {suffix or '(none)'!r}; a SCENE is a mesh "
                     f"file ({', '.join(MESH_SUFFIXES)}), a ROS map YAML (.yaml) or procedural:SEED")
