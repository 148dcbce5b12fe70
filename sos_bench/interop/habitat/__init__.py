"""Habitat interoperability: episode sets to and from habitat-lab's PointNav-v1 datasets.

    frames.py   our z-up world <-> habitat's y-up frame: points, the agent's start rotation
    files.py    the dataset files: layout, deterministic gzip JSON, reading both forms, scenes
    export.py   ``export_habitat``: an episode file -> a PointNav-v1 dataset (+ y-up scenes)
    import_.py  ``import_habitat``: a PointNav-v1 dataset -> an episode file with ground truth

Each module's docstring describes its part of the format (docs/habitat.md: the whole).
"""

from .export import GOAL_RADIUS, ExportReport, export_habitat
from .files import (DEFAULT_SCENE_PATH_PREFIX, FORMAT, MARKER, HabitatFormatError,
                    read_habitat_dataset, read_json_gz, resolve_habitat_scene, write_json_gz)
from .frames import (HABITAT_FORWARD, HABITAT_UP, habitat_rotation_to_yaw, habitat_to_z_up,
                     rotate_vector, yaw_to_habitat_rotation, z_up_to_habitat)
from .import_ import (DROP_RULES, FLAG_RULES, FLOOR_TOLERANCE, START_SNAP, ImportReport,
                      import_habitat)

__all__ = [
    "ExportReport", "ImportReport", "HabitatFormatError", "export_habitat", "import_habitat", "z_up_to_habitat",
    "habitat_to_z_up", "yaw_to_habitat_rotation", "habitat_rotation_to_yaw", "rotate_vector",
    "read_habitat_dataset", "resolve_habitat_scene", "DROP_RULES", "FLAG_RULES",
    "read_json_gz", "write_json_gz", "FORMAT", "DEFAULT_SCENE_PATH_PREFIX", "MARKER", "GOAL_RADIUS",
    "START_SNAP", "FLOOR_TOLERANCE", "HABITAT_FORWARD", "HABITAT_UP",
]
