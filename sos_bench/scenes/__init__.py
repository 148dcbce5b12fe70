"""Scenes: procedural apartments, mesh files and ROS occupancy maps, all as one ``Scene`` record.

``load_scene(arg)`` accepts the SCENE forms of every command: a mesh file path
(.glb/.gltf/.obj/.ply), a ROS map YAML path (.yaml/.yml), ``procedural:SEED`` (generator v1)
or ``procedural-v2:SEED`` (generator v2). ``ceiling`` (auto | none | HEIGHT) decides whether the
loader adds a ceiling (``sos_bench.scenes.ceilings``).
"""

from __future__ import annotations

from pathlib import Path

from ..errors import SceneError, did_you_mean
from .ceilings import CEILING_MODES, DEFAULT_CEILING, CeilingOption, apply_ceiling, parse_ceiling
from .scene import Scene

MESH_SUFFIXES = (".glb", ".gltf", ".obj", ".ply")
MAP_SUFFIXES = (".yaml", ".yml")
PROCEDURAL_PREFIX = "procedural:"
PROCEDURAL_V2_PREFIX = "procedural-v2:"
PROCEDURAL_PREFIXES = (PROCEDURAL_PREFIX, PROCEDURAL_V2_PREFIX)

__all__ = ["Scene", "load_scene", "MESH_SUFFIXES", "MAP_SUFFIXES", "PROCEDURAL_PREFIX",
           "PROCEDURAL_V2_PREFIX", "PROCEDURAL_PREFIXES", "is_procedural_source",
           "CEILING_MODES", "DEFAULT_CEILING", "CeilingOption", "parse_ceiling"]


def is_procedural_source(source: str) -> bool:
    """The SCENE argument names a generated scene (no file behind it)."""
    return str(source).startswith(PROCEDURAL_PREFIXES)


def _procedural_seed(arg: str, prefix: str) -> int:
    seed_text = arg[len(prefix):]
    try:
        seed = int(seed_text)
    except ValueError:
        raise SceneError(arg, f"the seed {seed_text!r} is not an integer; "
                         f"write {prefix}SEED, e.g. {prefix}0") from None
    if seed < 0:
        raise SceneError(arg, "the seed must be >= 0")
    return seed


def load_scene(arg: str, *, up: str | None = None, floor_height: float | None = None,
               spec=None, ceiling: str | float | CeilingOption = DEFAULT_CEILING) -> Scene:
    """Load a SCENE argument. ``up`` ('y'|'z') and ``floor_height`` apply to mesh files only;
    ``ceiling`` ('auto' | 'none' | a height in m above the floor) to every form."""
    from ..spec import DEFAULT_SPEC

    spec = spec or DEFAULT_SPEC
    arg = str(arg)
    choice = parse_ceiling(ceiling, arg)
    return apply_ceiling(_load_as_is(arg, up=up, floor_height=floor_height, spec=spec),
                         choice, spec)


def _load_as_is(arg: str, *, up, floor_height, spec) -> Scene:
    if arg.startswith(PROCEDURAL_PREFIX):
        from .procedural import procedural_scene

        return procedural_scene(_procedural_seed(arg, PROCEDURAL_PREFIX))
    if arg.startswith(PROCEDURAL_V2_PREFIX):
        from .procedural_v2 import procedural_v2_scene

        return procedural_v2_scene(_procedural_seed(arg, PROCEDURAL_V2_PREFIX))
    path = Path(arg)
    suffix = path.suffix.lower()
    if suffix in MAP_SUFFIXES:
        from .rosmaps import load_ros_map

        return load_ros_map(path, spec=spec)
    if suffix in MESH_SUFFIXES:
        from .meshes import load_mesh

        return load_mesh(path, up=up, floor_height=floor_height)
    if arg.startswith("procedural") or ":" in arg and not path.exists():
        raise SceneError(arg, "unknown scene form; write procedural:SEED, procedural-v2:SEED, "
                         f"a mesh file ({', '.join(MESH_SUFFIXES)}) or a ROS map YAML."
                         + did_you_mean(arg.split(":")[0] + ":", PROCEDURAL_PREFIXES))
    raise SceneError(arg, f"unsupported file type {suffix or '(none)'!r}; a SCENE is a mesh "
                     f"file ({', '.join(MESH_SUFFIXES)}), a ROS map YAML (.yaml), "
                     "procedural:SEED or procedural-v2:SEED")
