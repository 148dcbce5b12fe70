"""Episode record and episode-file schemas v1 and v2 (docs/spec.md quotes ``SCHEMA_DOC``).

Schema v2 (surface targets, docs/spec.md section 16) is v1 plus the columns of
``SURFACE_COLUMNS_SCHEMA`` (``target_kind``, ``target_normal``). A file is written as v1 when
every episode is a point target (the bytes of v1 files do not change) and as v2 otherwise;
both are read, a v1 file's episodes being point targets with a zero normal.

An episode file is one Parquet file: one row per episode with the columns of ``EPISODE_SCHEMA``,
and the key-value metadata key ``sos_bench`` holding ``EpisodeSetMetadata`` as JSON.

Decisions of schema v1:
- 3-vectors are fixed-size lists (``fixed_size_list<double>[3]``) and polylines are lists of
  fixed-size pairs (``list<fixed_size_list<double>[2]>``): the Parquet file keeps the Arrow schema,
  so pyarrow reads the fixed sizes back, and pandas reads them as numpy arrays.
- Every column is required (non-nullable); a null anywhere, also inside a list, is refused.
- Extra columns are allowed and ignored by the readers (forward compatibility); missing or
  mistyped columns are refused. Unknown keys in the metadata JSON are ignored likewise.
"""

from __future__ import annotations

import json
import math
import operator
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
import pyarrow as pa

from sos_bench import __version__
from sos_bench.spec import Spec
from sos_bench.surface import POINT, SURFACE, TARGET_KINDS

SCHEMA_VERSION = "1"
"""The version of files of point targets only (the paper's episodes)."""
SURFACE_SCHEMA_VERSION = "2"
"""The version of files holding surface targets: v1's columns and ``SURFACE_COLUMNS_SCHEMA``'s."""
READABLE_SCHEMA_VERSIONS = (SCHEMA_VERSION, SURFACE_SCHEMA_VERSION)
METADATA_KEY = "sos_bench"
"""Parquet key-value metadata key holding ``EpisodeSetMetadata.to_json()``."""

VEC3 = pa.list_(pa.float64(), 3)
POLYLINE = pa.list_(pa.list_(pa.float64(), 2))

EPISODE_SCHEMA = pa.schema(
    [
        pa.field("episode_id", pa.string(), nullable=False),
        pa.field("scene_id", pa.string(), nullable=False),
        pa.field("split", pa.string(), nullable=False),
        pa.field("start_position", VEC3, nullable=False),
        pa.field("start_yaw", pa.float64(), nullable=False),
        pa.field("target_position", VEC3, nullable=False),
        pa.field("euclidean_distance", pa.float64(), nullable=False),
        pa.field("geodesic_distance", pa.float64(), nullable=False),
        pa.field("geodesic_ratio", pa.float64(), nullable=False),
        pa.field("inspection_goal", VEC3, nullable=False),
        pa.field("inspection_path", POLYLINE, nullable=False),
        pa.field("inspection_path_length", pa.float64(), nullable=False),
        pa.field("navigation_path", POLYLINE, nullable=False),
        pa.field("navigation_path_length", pa.float64(), nullable=False),
        pa.field("navigation_visible_length", pa.float64(), nullable=False),
        pa.field("visible_cell_count", pa.int64(), nullable=False),
        pa.field("seed", pa.int64(), nullable=False),
    ]
)

SURFACE_COLUMNS_SCHEMA = pa.schema(
    [
        pa.field("target_kind", pa.string(), nullable=False),
        pa.field("target_normal", VEC3, nullable=False),
    ]
)
EPISODE_SCHEMA_V2 = pa.schema(list(EPISODE_SCHEMA) + list(SURFACE_COLUMNS_SCHEMA))


def episode_schema(version: str) -> pa.Schema:
    """The columns of an episode file of schema ``version`` (one of READABLE_SCHEMA_VERSIONS)."""
    return EPISODE_SCHEMA_V2 if version == SURFACE_SCHEMA_VERSION else EPISODE_SCHEMA


def schema_version_of(episodes: Any) -> str:
    """The schema version a set of episodes needs: v2 when any is a surface target."""
    return (
        SURFACE_SCHEMA_VERSION if any(e.target_kind != POINT for e in episodes) else SCHEMA_VERSION
    )


SCHEMA_DOC = {
    "episode_id": "unique id of the episode within the file (string)",
    "scene_id": "id of the scene the episode is in; a key of the metadata's `scenes` (string)",
    "split": "dataset split the episode belongs to, e.g. `val` (string)",
    "start_position": "world x, y, z of the robot's start; z is the floor height (m, [3])",
    "start_yaw": "start heading, counter-clockwise from +x (rad)",
    "target_position": "world x, y, z of the 3D target T (m, [3])",
    "euclidean_distance": "straight-line distance from S to T on the floor plane (m)",
    "geodesic_distance": "shortest-path length from S to T on the navigable grid; equals "
    "navigation_path_length (m)",
    "geodesic_ratio": "geodesic_distance / euclidean_distance (1)",
    "inspection_goal": "world x, y, z of G_opt, the closest viewpoint that sees T, on the floor "
    "(m, [3])",
    "inspection_path": "x, y polyline of the shortest path from S to G_opt (m, [K, 2], K >= 1)",
    "inspection_path_length": "length of inspection_path (m)",
    "navigation_path": "x, y polyline of the shortest path from S to the position of T (m, [K, 2], "
    "K >= 1)",
    "navigation_path_length": "length of navigation_path (m)",
    "navigation_visible_length": "length along navigation_path before its first viewpoint that "
    "sees T (m)",
    "visible_cell_count": "number of free grid cells from which T is visible (count)",
    "seed": "random seed the episode was drawn with (int64)",
}

VECTOR_COLUMNS = ("start_position", "target_position", "inspection_goal", "target_normal")
POLYLINE_COLUMNS = ("inspection_path", "navigation_path")
STRING_COLUMNS = ("episode_id", "scene_id", "split", "target_kind")
INT_COLUMNS = ("visible_cell_count", "seed")
_INT64 = np.iinfo(np.int64)


def readonly_array(array: np.ndarray) -> np.ndarray:
    """A read-only private float64 copy of ``array`` (the records' vectors and polylines)."""
    array = np.array(array, dtype=np.float64)  # always a private copy
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Episode:
    """One episode; vectors are read-only float64 arrays, [3] or polylines [K, 2] (K >= 1)."""

    episode_id: str
    scene_id: str
    split: str
    start_position: np.ndarray
    start_yaw: float
    target_position: np.ndarray
    euclidean_distance: float
    geodesic_distance: float
    geodesic_ratio: float
    inspection_goal: np.ndarray
    inspection_path: np.ndarray
    inspection_path_length: float
    navigation_path: np.ndarray
    navigation_path_length: float
    navigation_visible_length: float
    visible_cell_count: int
    seed: int
    target_kind: str = POINT
    """``point`` or ``surface`` (schema v2; a v1 file's episodes are point targets)."""
    target_normal: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """n_T of a surface target (unit); zero for a point target."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            object.__setattr__(self, f.name, _coerce(f.name, value))
        if self.target_kind not in TARGET_KINDS:
            raise ValueError(
                f"Episode.target_kind must be one of {', '.join(TARGET_KINDS)}, "
                f"got {self.target_kind!r}"
            )
        length = float(np.linalg.norm(self.target_normal))
        if self.target_kind == SURFACE and not abs(length - 1.0) <= 1e-6:
            raise ValueError(
                f"Episode.target_normal of a surface target must be a unit vector, "
                f"got length {length!r}"
            )
        if self.target_kind == POINT and length != 0.0:
            raise ValueError("Episode.target_normal of a point target must be 0, 0, 0")

    @property
    def is_surface(self) -> bool:
        return self.target_kind == SURFACE

    @property
    def surface_normal(self) -> np.ndarray | None:
        """n_T of a surface target, None for a point target (the visibility rules' argument)."""
        return self.target_normal if self.is_surface else None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Episode):
            return NotImplemented
        return all(same_value(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))

    # arrays are compared by value: an Episode is not a dict key. mypy has no way to say
    # "unhashable" other than this assignment, which it reports against object.__hash__.
    __hash__ = None  # type: ignore[assignment]

    def to_row(self, schema_version: str | None = None) -> dict[str, Any]:
        """Column name -> plain Python value (str, float, int, nested lists of float), for the
        columns of ``schema_version`` (default: the one this episode needs, v1 for a point
        target)."""
        version = schema_version_of([self]) if schema_version is None else schema_version
        names = episode_schema(version).names
        return {name: to_python(getattr(self, name)) for name in names}

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> Episode:
        """Build from a mapping with (at least) every column of schema v1; extra keys are
        ignored, the surface columns of v2 default to a point target."""
        optional = set(SURFACE_COLUMNS_SCHEMA.names)
        missing = [f.name for f in fields(cls) if f.name not in row and f.name not in optional]
        if missing:
            raise ValueError(f"episode row lacks field(s): {', '.join(missing)}")
        return cls(**{f.name: row[f.name] for f in fields(cls) if f.name in row})


def _coerce(name: str, value: Any) -> Any:
    if name in STRING_COLUMNS:
        return check_string("Episode", name, value)
    if name in INT_COLUMNS:
        return check_int64("Episode", name, value)
    if name in VECTOR_COLUMNS:
        array = as_float_array(name, value)
        if array.shape != (3,):
            raise ValueError(f"Episode.{name} must have shape (3,), got {array.shape}")
        return readonly_array(array)
    if name in POLYLINE_COLUMNS:
        array = as_float_array(name, value)
        if array.ndim != 2 or array.shape[1] != 2 or array.shape[0] < 1:
            raise ValueError(
                f"Episode.{name} must have shape (K, 2) with K >= 1, got {array.shape}"
            )
        return readonly_array(array)
    return check_float("Episode", name, value)


def check_string(record: str, name: str, value: Any) -> str:
    """``value`` if it is a non-empty string; else ValueError naming ``record.name``."""
    if not isinstance(value, str) or not value:
        raise ValueError(f"{record}.{name} must be a non-empty string, got {value!r}")
    return value


def check_int64(record: str, name: str, value: Any) -> int:
    """``value`` as an int if it is an integer (not a bool) within int64; else ValueError."""
    try:
        number = operator.index(value)
    except TypeError:
        raise ValueError(f"{record}.{name} must be an integer, got {value!r}") from None
    if isinstance(value, (bool, np.bool_)) or not _INT64.min <= number <= _INT64.max:
        raise ValueError(f"{record}.{name} must be an int64, got {value!r}")
    return int(number)


def check_float(record: str, name: str, value: Any) -> float:
    """``value`` as a float; ValueError naming ``record.name`` when it is not a number."""
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{record}.{name} must be a number, got {value!r}") from None


def as_float_array(name: str, value: Any, record: str = "Episode") -> np.ndarray:
    """``value`` as a float64 array (a pandas object array of rows too); ValueError naming
    ``record.name`` when it is None or not numbers."""
    if value is None:
        raise ValueError(f"{record}.{name} must be an array, got None")
    if isinstance(value, np.ndarray) and value.dtype == object:
        value = list(value)  # pandas reads a polyline as an object array of [2] arrays
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{record}.{name} must be an array of numbers: {error}") from None


def same_value(a: Any, b: Any) -> bool:
    """Equality of record fields: arrays by value, NaN equal to NaN."""
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and np.array_equal(a, b, equal_nan=True)
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def to_python(value: Any) -> Any:
    """A field as a plain Python value (arrays as nested lists), for a Parquet row."""
    return value.tolist() if isinstance(value, np.ndarray) else value


@dataclass(frozen=True)
class EpisodeSetMetadata:
    """What an episode file records about how it was made.

    spec: the Spec the ground truth was computed with (it holds the target height rule as
    target_height_min/max). generator: the generator's parameters, any JSON-able dict.
    scenes: {scene_id: {"source": str, "sha256": str}} for every scene an episode uses.
    ``generator`` and ``scenes`` are stored in their JSON form (tuples become lists, numpy
    scalars plain numbers), so a metadata read back from a file equals the one written.
    """

    spec: Spec
    generator: dict = field(default_factory=dict)
    scenes: dict = field(default_factory=dict)
    schema_version: str = SCHEMA_VERSION
    sos_bench_version: str = __version__

    def __post_init__(self) -> None:
        if not isinstance(self.spec, Spec):
            raise ValueError(f"EpisodeSetMetadata.spec must be a Spec, got {type(self.spec)}")
        if not isinstance(self.generator, Mapping):
            raise ValueError("EpisodeSetMetadata.generator must be a dict")
        if not isinstance(self.scenes, Mapping):
            raise ValueError("EpisodeSetMetadata.scenes must be a dict")
        for scene_id, entry in self.scenes.items():
            if not isinstance(entry, Mapping) or not all(
                isinstance(entry.get(key), str) for key in ("source", "sha256")
            ):
                raise ValueError(
                    f"EpisodeSetMetadata.scenes[{scene_id!r}] must be a dict with "
                    f"string 'source' and 'sha256', got {entry!r}"
                )
        object.__setattr__(self, "generator", _canonical(self.generator))
        object.__setattr__(self, "scenes", _canonical(self.scenes))

    def to_dict(self) -> dict:
        return {
            "schema_version": self.schema_version,
            "sos_bench_version": self.sos_bench_version,
            "spec": self.spec.to_dict(),
            "generator": self.generator,
            "scenes": self.scenes,
        }

    def to_json(self) -> str:
        """Deterministic JSON: sorted keys, compact separators, no NaN or infinity."""
        return _dumps(self.to_dict())

    @classmethod
    def from_dict(cls, data: Mapping) -> EpisodeSetMetadata:
        if not isinstance(data, Mapping):
            raise ValueError("episode-set metadata must be a JSON object")
        missing = [
            k
            for k in ("schema_version", "sos_bench_version", "spec", "generator", "scenes")
            if k not in data
        ]
        if missing:
            raise ValueError(f"episode-set metadata lacks key(s): {', '.join(missing)}")
        if not isinstance(data["spec"], Mapping):
            raise ValueError("episode-set metadata 'spec' must be a JSON object")
        return cls(
            spec=Spec.from_dict(dict(data["spec"])),
            generator=data["generator"],
            scenes=data["scenes"],
            schema_version=str(data["schema_version"]),
            sos_bench_version=str(data["sos_bench_version"]),
        )

    @classmethod
    def from_json(cls, text: str | bytes) -> EpisodeSetMetadata:
        return cls.from_dict(_loads(text))

    @staticmethod
    def version_of(text: str | bytes) -> str:
        """The schema_version of a metadata JSON, read alone (the rest may differ by version)."""
        data = _loads(text)
        if not isinstance(data, Mapping) or "schema_version" not in data:
            raise ValueError("episode-set metadata lacks key 'schema_version'")
        return str(data["schema_version"])


def _loads(text: str | bytes) -> Any:
    try:
        return json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"episode-set metadata is not valid JSON: {error}") from None


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON-serialisable")


def _dumps(data: Any) -> str:
    try:
        return json.dumps(
            data, sort_keys=True, separators=(",", ":"), allow_nan=False, default=_json_default
        )
    except (TypeError, ValueError) as error:
        raise ValueError(f"episode-set metadata cannot be stored as JSON: {error}") from None


def _canonical(data: Mapping) -> dict:
    return json.loads(_dumps(dict(data)))
