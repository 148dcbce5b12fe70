"""Files: reading and writing habitat-lab PointNav-v1 dataset files, and finding their scenes.

Layout (habitat-lab ``PointNavDatasetV1``, e.g. ``data/datasets/pointnav/gibson/v1/``)::

    OUT_DIR/{split}/{split}.json.gz            {"episodes": [], "sos_bench": {...}}  (stub)
    OUT_DIR/{split}/content/{scene}.json.gz    {"episodes": [...]}  one file per scene

habitat-lab reads the per-scene files whenever ``content/`` exists beside the split file
(``{scene}`` is the scene_id's file name without extension) and otherwise the split file's own
``episodes``; ``read_habitat_dataset`` reads both forms the same way. The stub's extra
``sos_bench`` key (the episode file's metadata: spec, generator, scenes) is ignored by
habitat-lab.

Files are deterministic (sorted keys, compact JSON, gzip with mtime 0 and no file name) and
written atomically.
"""

from __future__ import annotations

import gzip
import io
import json
from pathlib import Path

from ...errors import SceneError, SchemaError
from ...io_utils import atomic_write_bytes

__all__ = ["FORMAT", "DEFAULT_SCENE_PATH_PREFIX", "MARKER", "HabitatFormatError",
           "write_json_gz", "read_json_gz", "read_habitat_dataset", "resolve_habitat_scene"]

FORMAT = "habitat-pointnav-v1"
DEFAULT_SCENE_PATH_PREFIX = "data/scene_datasets/"
"""habitat-lab strips this from scene_ids before joining them to ``scenes_dir``."""
MARKER = "sos_bench_schema_version"
"""info key that marks an episode written by ``export_habitat``."""


class HabitatFormatError(SchemaError):
    """A habitat dataset file that cannot be read as PointNav-v1 (names the file and episode)."""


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
