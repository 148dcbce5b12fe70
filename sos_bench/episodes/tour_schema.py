"""Tour episode record and episode-file schema v3 (docs/spec.md "Tour episodes").

A tour episode is one start S and K targets T_1..T_K (1 <= K <= MAX_TOUR_TARGETS, point or
surface targets), with the ground truth of ``sos_bench.tours``: the shortest tour through the
candidate sets G_k in any order, the tour in the order of increasing straight-line distance and
the greedy tour (``tours.greedy_tour``), and the length of the shortest tour of every non-empty
subset of the targets. A v3 file is one Parquet file, one row per episode with the columns of
``TOUR_EPISODE_SCHEMA`` (per-target fields as lists of K entries, polylines as in v1), and the
metadata key ``sos_bench`` holding ``EpisodeSetMetadata`` with schema_version "3".

``TourEpisode.__post_init__`` refuses (ValueError naming the field) any record whose ground truth
does not match its targets: list lengths other than K, an order that is not a permutation, a path
that does not start at S, lengths that are negative or not those of their paths, subset lengths
not of 2^K - 1 entries or whose last is not the tour length, an empty candidate set, and K above
MAX_TOUR_TARGETS. Reading a v3 file builds the records, so every such file is refused on read.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import pyarrow as pa

from sos_bench.episodes.schema import (
    POLYLINE,
    VEC3,
    as_float_array,
    check_float,
    check_int64,
    check_string,
    readonly_array,
    same_value,
    to_python,
)
from sos_bench.observation import MAX_TOUR_TARGETS
from sos_bench.surface import POINT, SURFACE, TARGET_KINDS

TOUR_SCHEMA_VERSION = "3"
"""The version of files of tour episodes (``TourEpisode``)."""

_LENGTH_TOLERANCE = 1e-6
"""m, relative to 1 + the length: a stored length and the length of its polyline agree to this."""

TOUR_EPISODE_SCHEMA = pa.schema(
    [
        pa.field("episode_id", pa.string(), nullable=False),
        pa.field("scene_id", pa.string(), nullable=False),
        pa.field("split", pa.string(), nullable=False),
        pa.field("start_position", VEC3, nullable=False),
        pa.field("start_yaw", pa.float64(), nullable=False),
        pa.field("target_positions", pa.list_(VEC3), nullable=False),
        pa.field("target_kinds", pa.list_(pa.string()), nullable=False),
        pa.field("target_normals", pa.list_(VEC3), nullable=False),
        pa.field("euclidean_distances", pa.list_(pa.float64()), nullable=False),
        pa.field("visible_cell_counts", pa.list_(pa.int64()), nullable=False),
        pa.field("tour_path", POLYLINE, nullable=False),
        pa.field("tour_length", pa.float64(), nullable=False),
        pa.field("tour_order", pa.list_(pa.int64()), nullable=False),
        pa.field("tour_goals", POLYLINE, nullable=False),
        pa.field("first_seen_lengths", pa.list_(pa.float64()), nullable=False),
        pa.field("subset_tour_lengths", pa.list_(pa.float64()), nullable=False),
        pa.field("nearest_first_order", pa.list_(pa.int64()), nullable=False),
        pa.field("nearest_first_path", POLYLINE, nullable=False),
        pa.field("nearest_first_length", pa.float64(), nullable=False),
        pa.field("greedy_order", pa.list_(pa.int64()), nullable=False),
        pa.field("greedy_path", POLYLINE, nullable=False),
        pa.field("greedy_length", pa.float64(), nullable=False),
        pa.field("max_steps", pa.int64(), nullable=False),
        pa.field("seed", pa.int64(), nullable=False),
    ]
)
"""The columns of a v3 episode file, in file order (the fields of ``TourEpisode``)."""

TOUR_POLYLINE_COLUMNS = ("tour_path", "tour_goals", "nearest_first_path", "greedy_path")

SCHEMA_DOC = {
    "episode_id": "unique id of the episode within the file (string)",
    "scene_id": "id of the scene the episode is in; a key of the metadata's `scenes` (string)",
    "split": "dataset split the episode belongs to, e.g. `test` (string)",
    "start_position": "world x, y, z of the robot's start; z is the floor height (m, [3])",
    "start_yaw": "start heading, counter-clockwise from +x (rad)",
    "target_positions": "world x, y, z of the targets T_1..T_K (m, [K, 3], 1 <= K <= 5)",
    "target_kinds": "`point` or `surface`, per target ([K] strings)",
    "target_normals": "n_T of each surface target (unit); 0, 0, 0 for a point target ([K, 3])",
    "euclidean_distances": "straight-line distance from S to each T_k on the floor plane (m, [K])",
    "visible_cell_counts": "the size of each G_k: free grid cells from which T_k is visible, "
    "each >= 1 (count, [K])",
    "tour_path": "x, y polyline of the shortest tour from S through a goal of every G_k, in any "
    "order (m, [M, 2], starts at S)",
    "tour_length": "length of tour_path (m)",
    "tour_order": "the targets in the order the shortest tour serves them (a permutation of "
    "0..K-1)",
    "tour_goals": "x, y of the shortest tour's goals, one per leg, in order; a goal serves every "
    "target whose G_k holds it (m, [L, 2], 1 <= L <= K)",
    "first_seen_lengths": "per target, the arc length along tour_path of the goal serving it "
    "(m, [K])",
    "subset_tour_lengths": "for every non-empty subset of the targets (index mask - 1, bit k = "
    "T_k), the length of the shortest tour serving exactly those; the last entry is tour_length "
    "(m, [2^K - 1])",
    "nearest_first_order": "the targets by increasing euclidean_distances, ties by index (a "
    "permutation of 0..K-1)",
    "nearest_first_path": "x, y polyline of the shortest tour serving the targets in "
    "nearest_first_order (m, [M, 2], starts at S)",
    "nearest_first_length": "length of nearest_first_path (m)",
    "greedy_order": "the targets in the order the greedy tour serves them (a permutation of "
    "0..K-1)",
    "greedy_path": "x, y polyline from S of repeatedly the shortest path to the nearest unseen "
    "G_k (m, [M, 2], starts at S)",
    "greedy_length": "length of greedy_path (m)",
    "max_steps": "the episode's step budget: ceil(2 * tour_length / 0.35 m) + 20 * K (steps)",
    "seed": "random seed the episode was drawn with (int64)",
}

_RECORD = "TourEpisode"
_STRINGS = ("episode_id", "scene_id", "split")
_FLOATS = ("start_yaw", "tour_length", "nearest_first_length", "greedy_length")
_INTS = ("max_steps", "seed")
_ORDERS = ("tour_order", "nearest_first_order", "greedy_order")
_PATHS = (
    ("tour_path", "tour_length"),
    ("nearest_first_path", "nearest_first_length"),
    ("greedy_path", "greedy_length"),
)


@dataclass(frozen=True, eq=False)
class TourEpisode:
    """One tour episode (module docstring); arrays are read-only float64 copies."""

    episode_id: str
    scene_id: str
    split: str
    start_position: np.ndarray
    start_yaw: float
    target_positions: np.ndarray
    target_kinds: tuple[str, ...]
    target_normals: np.ndarray
    euclidean_distances: np.ndarray
    visible_cell_counts: tuple[int, ...]
    tour_path: np.ndarray
    tour_length: float
    tour_order: tuple[int, ...]
    tour_goals: np.ndarray
    first_seen_lengths: np.ndarray
    subset_tour_lengths: np.ndarray
    nearest_first_order: tuple[int, ...]
    nearest_first_path: np.ndarray
    nearest_first_length: float
    greedy_order: tuple[int, ...]
    greedy_path: np.ndarray
    greedy_length: float
    max_steps: int
    seed: int

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        for name in _STRINGS:
            put(name, check_string(_RECORD, name, getattr(self, name)))
        for name in _FLOATS:
            put(name, check_float(_RECORD, name, getattr(self, name)))
        for name in _INTS:
            put(name, check_int64(_RECORD, name, getattr(self, name)))
        put("start_position", _array("start_position", self.start_position, (3,)))
        positions = as_float_array("target_positions", self.target_positions, _RECORD)
        if positions.ndim != 2 or positions.shape[1] != 3:
            raise ValueError(
                f"{_RECORD}.target_positions must have shape (K, 3), got {positions.shape}"
            )
        k = len(positions)
        if not 1 <= k <= MAX_TOUR_TARGETS:
            raise ValueError(
                f"{_RECORD}.target_positions holds {k} targets; a tour episode has 1 to "
                f"{MAX_TOUR_TARGETS} (MAX_TOUR_TARGETS)"
            )
        put("target_positions", readonly_array(positions))
        put("target_kinds", _strings("target_kinds", self.target_kinds, k))
        put("target_normals", _array("target_normals", self.target_normals, (k, 3)))
        put("euclidean_distances", _array("euclidean_distances", self.euclidean_distances, (k,)))
        put("visible_cell_counts", _ints("visible_cell_counts", self.visible_cell_counts, k))
        put("first_seen_lengths", _array("first_seen_lengths", self.first_seen_lengths, (k,)))
        subsets = as_float_array("subset_tour_lengths", self.subset_tour_lengths, _RECORD)
        if subsets.shape != ((1 << k) - 1,):
            raise ValueError(
                f"{_RECORD}.subset_tour_lengths has shape {subsets.shape}; {k} targets have "
                f"2^K - 1 = {(1 << k) - 1} non-empty subsets"
            )
        put("subset_tour_lengths", readonly_array(subsets))
        for name in _ORDERS:
            put(name, _permutation(name, getattr(self, name), k))
        for name in TOUR_POLYLINE_COLUMNS:
            put(name, _array(name, getattr(self, name), (None, 2)))
        self._check_ground_truth()

    def _check_ground_truth(self) -> None:
        k = self.target_count
        for kind, normal, t in zip(self.target_kinds, self.target_normals, range(k), strict=True):
            if kind not in TARGET_KINDS:
                raise ValueError(
                    f"{_RECORD}.target_kinds[{t}] must be one of {', '.join(TARGET_KINDS)}, "
                    f"got {kind!r}"
                )
            length = float(np.linalg.norm(normal))
            if kind == SURFACE and not abs(length - 1.0) <= 1e-6:
                raise ValueError(
                    f"{_RECORD}.target_normals[{t}] of a surface target must be a unit vector, "
                    f"got length {length!r}"
                )
            if kind == POINT and length != 0.0:
                raise ValueError(f"{_RECORD}.target_normals[{t}] of a point target must be 0, 0, 0")
        for t, count in enumerate(self.visible_cell_counts):
            if count < 1:
                raise ValueError(
                    f"{_RECORD}.visible_cell_counts[{t}] is {count}: target {t} is seen from "
                    "nowhere (its candidate set G_k is empty, e.g. a target inside a wall)"
                )
        for name in ("euclidean_distances", "first_seen_lengths", "subset_tour_lengths"):
            values = getattr(self, name)
            bad = np.flatnonzero(~(values >= 0))
            if bad.size:
                raise ValueError(
                    f"{_RECORD}.{name}[{int(bad[0])}] is {float(values[bad[0]])!r}; it is a "
                    "length, never negative"
                )
        if self.max_steps < 1:
            raise ValueError(f"{_RECORD}.max_steps must be >= 1, got {self.max_steps}")
        start = self.start_position[:2]
        for path, length_name in _PATHS:
            points, stored = getattr(self, path), getattr(self, length_name)
            if not stored >= 0:
                raise ValueError(f"{_RECORD}.{length_name} is {stored!r}; it is a length")
            if np.abs(points[0] - start).max() > _LENGTH_TOLERANCE:
                raise ValueError(
                    f"{_RECORD}.{path} does not begin at start_position (it begins at "
                    f"{points[0].tolist()})"
                )
            actual = _polyline_length(points)
            if abs(actual - stored) > _LENGTH_TOLERANCE * (1 + stored):
                raise ValueError(
                    f"{_RECORD}.{length_name} is {stored:.6g} but its path {path} is "
                    f"{actual:.6g} m long"
                )
        goals = self.tour_goals
        if not 1 <= len(goals) <= k:
            raise ValueError(
                f"{_RECORD}.tour_goals holds {len(goals)} goals for {k} targets (1 to K)"
            )
        if np.abs(goals[-1] - self.tour_path[-1]).max() > _LENGTH_TOLERANCE:
            raise ValueError(f"{_RECORD}.tour_path does not end at the last of tour_goals")
        last = float(self.subset_tour_lengths[-1])
        if abs(last - self.tour_length) > _LENGTH_TOLERANCE * (1 + self.tour_length):
            raise ValueError(
                f"{_RECORD}.subset_tour_lengths' last entry (all targets) is {last:.6g} but "
                f"tour_length is {self.tour_length:.6g}"
            )
        late = np.flatnonzero(
            self.first_seen_lengths > self.tour_length + _LENGTH_TOLERANCE * (1 + self.tour_length)
        )
        if late.size:
            raise ValueError(
                f"{_RECORD}.first_seen_lengths[{int(late[0])}] is "
                f"{float(self.first_seen_lengths[late[0]]):.6g}, beyond tour_length "
                f"{self.tour_length:.6g}"
            )
        floor = np.hypot(*(self.target_positions[:, :2] - start).T)
        off = np.flatnonzero(np.abs(floor - self.euclidean_distances) > _LENGTH_TOLERANCE)
        if off.size:
            t = int(off[0])
            raise ValueError(
                f"{_RECORD}.euclidean_distances[{t}] is {float(self.euclidean_distances[t]):.6g}"
                f", but start_position and target_positions[{t}] are {float(floor[t]):.6g} m "
                "apart on the floor (a target moved without its ground truth?)"
            )

    @property
    def target_count(self) -> int:
        """K, the number of targets."""
        return len(self.target_positions)

    @property
    def target_surface_normals(self) -> tuple[np.ndarray | None, ...]:
        """Per target: n_T of a surface target, None for a point target (the visibility
        rules' argument, as ``Episode.surface_normal``)."""
        return tuple(
            normal if kind == SURFACE else None
            for kind, normal in zip(self.target_kinds, self.target_normals, strict=True)
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TourEpisode):
            return NotImplemented
        return all(same_value(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))

    # arrays are compared by value: a TourEpisode is not a dict key (as Episode).
    __hash__ = None  # type: ignore[assignment]

    def to_row(self, schema_version: str | None = None) -> dict[str, Any]:
        """Column name -> plain Python value (str, float, int, nested lists), for the columns
        of ``TOUR_EPISODE_SCHEMA`` (schema_version, if given, must be "3")."""
        if schema_version not in (None, TOUR_SCHEMA_VERSION):
            raise ValueError(
                f"a TourEpisode is written as schema_version {TOUR_SCHEMA_VERSION!r}, "
                f"not {schema_version!r}"
            )
        row = {}
        for name in TOUR_EPISODE_SCHEMA.names:
            value = getattr(self, name)
            row[name] = list(value) if isinstance(value, tuple) else to_python(value)
        return row

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> TourEpisode:
        """Build from a mapping with (at least) every column of schema v3; extra keys are
        ignored."""
        missing = [f.name for f in fields(cls) if f.name not in row]
        if missing:
            raise ValueError(f"tour episode row lacks field(s): {', '.join(missing)}")
        return cls(**{f.name: row[f.name] for f in fields(cls)})


def _array(name: str, value: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    """A read-only float64 copy of value with this shape (None: any length >= 1)."""
    array = as_float_array(name, value, _RECORD)
    if array.ndim != len(shape) or any(
        (n < 1 if want is None else n != want) for n, want in zip(array.shape, shape, strict=True)
    ):
        wanted = ", ".join("M >= 1" if n is None else str(n) for n in shape)
        raise ValueError(f"{_RECORD}.{name} must have shape ({wanted}), got {array.shape}")
    return readonly_array(array)


def _sequence(name: str, value: Any, k: int) -> list[Any]:
    if isinstance(value, (str, bytes)) or value is None:
        raise ValueError(f"{_RECORD}.{name} must be a sequence of {k} entries, got {value!r}")
    try:
        items = list(value)
    except TypeError:
        raise ValueError(
            f"{_RECORD}.{name} must be a sequence of {k} entries, got {value!r}"
        ) from None
    if len(items) != k:
        raise ValueError(f"{_RECORD}.{name} has {len(items)} entries for {k} targets")
    return items


def _strings(name: str, value: Any, k: int) -> tuple[str, ...]:
    return tuple(
        check_string(_RECORD, f"{name}[{t}]", v) for t, v in enumerate(_sequence(name, value, k))
    )


def _ints(name: str, value: Any, k: int) -> tuple[int, ...]:
    return tuple(
        check_int64(_RECORD, f"{name}[{t}]", v) for t, v in enumerate(_sequence(name, value, k))
    )


def _permutation(name: str, value: Any, k: int) -> tuple[int, ...]:
    order = _ints(name, value, k)
    if sorted(order) != list(range(k)):
        raise ValueError(f"{_RECORD}.{name} must be a permutation of 0..{k - 1}, got {order}")
    return order


def _polyline_length(points: np.ndarray) -> float:
    return float(np.hypot(*np.diff(points, axis=0).T).sum()) if len(points) > 1 else 0.0
