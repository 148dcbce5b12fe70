"""Habitat interoperability: episode sets to and from habitat-lab's PointNav-v1 datasets.

    frames.py   our z-up world <-> habitat's y-up frame: points, the agent's start rotation
    files.py    the dataset files: layout, deterministic gzip JSON, reading both forms, scenes
    export.py   ``export_habitat``: an episode file -> a PointNav-v1 dataset (+ y-up scenes)
    glb.py      the y-up .glb copy of a scene, float32 vertices that keep the scene's grid
    import_.py  ``import_habitat``: a PointNav-v1 dataset -> an episode file with ground truth

Each module's docstring describes its part of the format (docs/habitat.md: the whole).
"""

from .export import GOAL_RADIUS, ExportReport, export_habitat
from .files import (
    DEFAULT_SCENE_PATH_PREFIX,
    FORMAT,
    MARKER,
    HabitatFormatError,
    read_habitat_dataset,
    read_json_gz,
    resolve_habitat_scene,
    write_json_gz,
)
from .frames import (
    HABITAT_FORWARD,
    HABITAT_UP,
    habitat_rotation_to_yaw,
    habitat_to_z_up,
    rotate_vector,
    yaw_to_habitat_rotation,
    z_up_to_habitat,
)
from .import_ import (
    DROP_RULES,
    FLAG_RULES,
    FLOOR_TOLERANCE,
    START_SNAP,
    ImportReport,
    import_habitat,
)

__all__ = [
    "DEFAULT_SCENE_PATH_PREFIX",
    "DROP_RULES",
    "FLAG_RULES",
    "FLOOR_TOLERANCE",
    "FORMAT",
    "GOAL_RADIUS",
    "HABITAT_FORWARD",
    "HABITAT_UP",
    "MARKER",
    "START_SNAP",
    "ExportReport",
    "HabitatFormatError",
    "ImportReport",
    "export_habitat",
    "habitat_rotation_to_yaw",
    "habitat_to_z_up",
    "import_habitat",
    "read_habitat_dataset",
    "read_json_gz",
    "resolve_habitat_scene",
    "rotate_vector",
    "write_json_gz",
    "yaw_to_habitat_rotation",
    "z_up_to_habitat",
]
