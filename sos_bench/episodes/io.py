"""Write and read episode sets: one Parquet file, or a folder of one Parquet file per scene.

Writes are atomic (a temporary file beside the target, then os.replace) and deterministic: the
same episodes and metadata give byte-identical files with the same pyarrow version (the file
records pyarrow's version in its `created_by` field). Readers refuse, with ``SchemaError``
naming the file (and the episode and column), anything that is not a valid schema-v1 episode
file: missing or mistyped columns, nulls, non-finite numbers, duplicate ids, scene ids the
metadata does not list. (Positions are checked against the scene's grid where the scene is
loaded: ``evaluate.check_episodes_on_grid``.)

Schema v3 files (tour episodes, ``tour_schema.TourEpisode``) are read and written by the same
functions: ``read_episodes`` returns ``TourEpisode`` records for them, ``Episode`` records for
v1 and v2 files, and ``write_episodes`` writes v3 when given tour episodes. A v3 file's ground
truth is checked by building its records (``TourEpisode``'s checks), one line naming the episode.

Every data page written carries a Parquet page checksum (CRC-32 of its bytes) and every read
verifies it: a corrupted page is a ``SchemaError`` naming the file, never a changed value. Pages
without a checksum (files of earlier versions) are read unverified, as before.

A partitioned episode set is a folder of ``NNNNN-<scene_id>.parquet`` files, one per scene in
scene order (NNNNN the scene's index, so the file names sort in scene order), nothing else.
Every file is a complete schema-v1 episode file on its own: its metadata's ``scenes`` and
``generator.rejections`` list its own scene only, and ``generator.partition`` is
``{"index": i, "count": n}``; everything else is the metadata the single file would carry.
pyarrow.dataset, pandas, polars and duckdb read the folder as one table (no hive-style
``key=value`` folders, whose column would clash with the ``scene_id`` column). Every reader here
(``read_episodes``, ``read_episodes_table``) accepts the file or the folder; a folder reads as
the concatenation of its files in partition order with the merged metadata (equal to that of the
single file: ``partition`` dropped, ``scenes`` and ``rejections`` united), after checking that
all n parts are there and agree. The folder is written into a hidden temporary folder beside it
and renamed into place at the end: never half a dataset. Its ``episodes_sha256`` is the sha256
of the concatenated hex sha256 digests of its files, in partition order.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from sos_bench.episodes.schema import (
    METADATA_KEY,
    POLYLINE_COLUMNS,
    READABLE_SCHEMA_VERSIONS,
    SCHEMA_VERSION,
    Episode,
    EpisodeSetMetadata,
    episode_schema,
    schema_version_of,
)
from sos_bench.episodes.tour_schema import (
    TOUR_EPISODE_SCHEMA,
    TOUR_POLYLINE_COLUMNS,
    TOUR_SCHEMA_VERSION,
    TourEpisode,
)
from sos_bench.errors import OutputError, SchemaError, SosBenchError
from sos_bench.io_utils import OutputKind, atomic_path, check_output_path, file_sha256
from sos_bench.surface import POINT

PARTITION_KEY = "partition"
"""``generator`` key of a partition file's metadata: ``{"index": i, "count": n}``."""

ROW_GROUP_SIZE = 1024
"""Rows per Parquet row group; fixed so that the bytes do not depend on pyarrow's default."""

_WRITE_OPTIONS = dict(
    row_group_size=ROW_GROUP_SIZE,
    version="2.6",
    data_page_version="1.0",
    compression="zstd",
    compression_level=3,
    use_dictionary=True,
    write_statistics=True,
    store_schema=True,
    write_page_checksum=True,
)

READABLE_VERSIONS = (*READABLE_SCHEMA_VERSIONS, TOUR_SCHEMA_VERSION)
"""Every schema version this reader reads: v1 and v2 as ``Episode``, v3 as ``TourEpisode``."""


def file_columns(version: str) -> pa.Schema:
    """The columns of an episode file of schema ``version`` (one of READABLE_VERSIONS)."""
    return TOUR_EPISODE_SCHEMA if version == TOUR_SCHEMA_VERSION else episode_schema(version)


_READ_OPTIONS = dict(page_checksum_verification=True)
"""Every page that carries a checksum is verified on read (pages without one pass)."""

_CHECKSUM_FAILURE = "CRC checksum verification failed"
"""What pyarrow's error says when a page does not match its checksum."""


def _unreadable(path: Path, error: Exception) -> SchemaError:
    """The one-line error of a Parquet file that cannot be read: corrupted (a page fails its
    checksum) or not Parquet at all."""
    if _CHECKSUM_FAILURE in str(error):
        return SchemaError(
            f"{path}: corrupted: a Parquet page does not match its checksum ({error}); "
            "restore the file from its source or regenerate it"
        )
    return SchemaError(f"{path}: not a readable Parquet file ({error})")


def write_episodes(
    path: str | Path,
    episodes: Sequence[Episode | TourEpisode],
    metadata: EpisodeSetMetadata,
) -> None:
    """Write ``episodes`` (in the given order) and ``metadata`` to one Parquet file at ``path``
    (schema v3 for ``TourEpisode`` records, v1 or v2 for ``Episode`` records).

    Raises ValueError on a duplicate episode_id, a scene_id missing from ``metadata.scenes``
    or a metadata schema_version other than this writer's; then nothing is written.
    """
    table = _checked_table(episodes, metadata)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, **_WRITE_OPTIONS)


def episodes_to_bytes(
    episodes: Sequence[Episode | TourEpisode], metadata: EpisodeSetMetadata
) -> bytes:
    """The bytes ``write_episodes`` would write (for shipping a part between processes)."""
    table = _checked_table(episodes, metadata)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, **_WRITE_OPTIONS)
    return sink.getvalue().to_pybytes()


def _checked_table(
    episodes: Iterable[Episode | TourEpisode], metadata: EpisodeSetMetadata
) -> pa.Table:
    """The table of the episodes in the schema they need: v1 for point targets only (v1 files
    keep their bytes), v2 when any is a surface target, v3 for tour episodes (the metadata's
    "1" becomes "2" or "3"); tour and single-target episodes do not share a file."""
    if not isinstance(metadata, EpisodeSetMetadata):
        raise TypeError(f"metadata must be an EpisodeSetMetadata, got {type(metadata).__name__}")
    records: list[Episode | TourEpisode] = list(episodes)
    tours = sum(isinstance(e, TourEpisode) for e in records)
    if 0 < tours < len(records):
        raise ValueError("tour episodes and single-target episodes cannot share one file")
    needed = TOUR_SCHEMA_VERSION if tours else schema_version_of(records)
    if metadata.schema_version not in (SCHEMA_VERSION, needed):
        raise ValueError(
            f"cannot write schema_version {metadata.schema_version!r} for these episodes; this "
            f"writer writes schema_version {needed!r} for them"
        )
    if metadata.schema_version != needed:
        metadata = dataclasses.replace(metadata, schema_version=needed)
    return _episodes_to_table(records, metadata)


def partition_file_name(index: int, count: int, scene_id: str) -> str:
    """``NNNNN-<scene_id>.parquet``: the index zero-padded (>= 5 digits) so that names sort in
    scene order; characters other than letters, digits, ``.``, ``_`` and ``-`` become ``_``."""
    width = max(5, len(str(max(count - 1, 0))))
    safe = re.sub(r"[^A-Za-z0-9._-]", "_", scene_id)
    return f"{index:0{width}d}-{safe}.parquet"


def write_episode_folder(
    path: str | Path,
    parts: Iterable[tuple[Sequence[Episode | TourEpisode], EpisodeSetMetadata]],
    count: int | None = None,
) -> list[Path]:
    """Write a partitioned episode set: part k (its episodes and its metadata, which must list
    exactly one scene) to ``path/partition_file_name(k, n, scene_id)``, atomically as a whole.

    parts may be a generator (one scene in memory at a time); then ``count`` (n) is required.
    ``generator.partition`` is set to ``{"index": k, "count": n}`` in each part's metadata.
    An existing ``path`` is replaced only when it holds nothing but ``.parquet`` files (an
    earlier episode folder); anything else is refused. On any error nothing changes at ``path``.
    """
    path = Path(path)
    if count is None:
        parts = list(parts)
        count = len(parts)
    check_episode_folder_target(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    except OSError as error:
        raise OutputError(f"{path}: cannot write it ({error.strerror or error})") from None
    old = None
    names: list[str] = []
    try:
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes it 0700; a dataset is for sharing
        for index, (episodes, metadata) in enumerate(parts):
            if len(metadata.scenes) != 1:
                raise ValueError(
                    f"part {index}: a partition file lists exactly one scene, got "
                    f"{len(metadata.scenes)}"
                )
            generator = dict(metadata.generator)
            generator[PARTITION_KEY] = {"index": index, "count": count}
            metadata = EpisodeSetMetadata(
                spec=metadata.spec,
                generator=generator,
                scenes=metadata.scenes,
                schema_version=metadata.schema_version,
                sos_bench_version=metadata.sos_bench_version,
            )
            (scene_id,) = metadata.scenes
            names.append(partition_file_name(index, count, scene_id))
            pq.write_table(_checked_table(episodes, metadata), tmp / names[-1], **_WRITE_OPTIONS)
        if len(names) != count:
            raise ValueError(f"{len(names)} part(s) given for count={count}")
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
            os.rmdir(old)
            os.rename(path, old)
        os.rename(tmp, path)
    except BaseException as error:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and old.exists() and not path.exists():
            os.rename(old, path)
        if isinstance(error, OSError):
            raise OutputError(f"{path}: cannot write it ({error.strerror or error})") from None
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return [path / name for name in names]


def check_episode_folder_target(path: str | Path) -> None:
    """Refuse (SosBenchError) a ``path`` an episode folder cannot replace: a file, or a folder
    holding other things than ``.parquet`` files; then check it can be written at all."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise SosBenchError(
            f"{path}: exists and is a file; an episode folder cannot replace it "
            "(name the output FILE.parquet for one file)"
        )
    if path.is_dir():
        others = [p.name for p in path.iterdir() if p.suffix != ".parquet"]
        if others:
            raise SosBenchError(
                f"{path}: exists and holds other things than episode files "
                f"({', '.join(sorted(others)[:3])}); choose another --out"
            )
    check_output_path(path, folder=True)


def is_episode_file(path: Path) -> bool:
    """True when ``path`` is a Parquet file carrying episode metadata (what ``generate`` may
    replace); reads only the footer."""
    try:
        schema = pq.read_schema(path)
    except (pa.ArrowException, OSError):
        return False
    return METADATA_KEY.encode() in (schema.metadata or {})


EPISODE_OUTPUT = OutputKind("an episode file", is_episode_file)
"""What ``generate`` writes to FILE.parquet: it replaces an earlier episode file, nothing else."""


def read_episodes_metadata(path: str | Path) -> EpisodeSetMetadata:
    """Only the metadata of an episode file (its footer; no rows are read)."""
    path = Path(path)
    try:
        with pq.ParquetFile(path, **_READ_OPTIONS) as parquet:
            return _read_metadata(path, parquet.schema_arrow)
    except (pa.ArrowException, OSError) as error:
        raise _unreadable(path, error) from None


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def episode_folder_files(path: str | Path) -> list[Path]:
    """The Parquet files of an episode folder, by name (names starting with . or _ skipped,
    as pyarrow.dataset does)."""
    return sorted(
        p
        for p in Path(path).iterdir()
        if p.suffix == ".parquet" and p.is_file() and not p.name.startswith((".", "_"))
    )


def read_episodes_table(path: str | Path) -> tuple[pa.Table, EpisodeSetMetadata]:
    """The episode columns (exactly ``episode_schema`` of its version: ``EPISODE_SCHEMA`` for v1;
    extra columns dropped) and metadata, of
    an episode file or an episode folder (module docstring)."""
    path = Path(path)
    if not path.exists():
        raise SchemaError(f"{path}: episode file not found")
    if path.is_dir():
        return _read_folder_table(path)
    if not path.is_file():
        raise SchemaError(f"{path}: not a file")
    try:
        with pq.ParquetFile(path, **_READ_OPTIONS) as parquet:
            schema = parquet.schema_arrow
            metadata = _read_metadata(path, schema)
            columns = file_columns(metadata.schema_version)
            _check_columns(path, schema, columns)
            table = parquet.read(columns=columns.names, use_threads=False)
    except (pa.ArrowException, OSError) as error:
        raise _unreadable(path, error) from None
    table = table.select(columns.names)
    _check_values(path, table, metadata)
    return table.cast(columns), metadata


def _read_folder_table(path: Path) -> tuple[pa.Table, EpisodeSetMetadata]:
    files = _ordered_folder_files(path)
    tables, metas = [], []
    for file in files:
        table, meta = read_episodes_table(file)
        tables.append(table)
        metas.append(meta)
    metadata = _merge_metadata(path, files, metas)
    table = pa.concat_tables(tables) if len(tables) > 1 else tables[0]
    _check_values(path, table, metadata)  # episode ids unique across the files
    return table, metadata


def _ordered_folder_files(path: Path) -> list[Path]:
    """The folder's episode files in partition order, after checking that all parts are there."""
    files = episode_folder_files(path)
    if not files:
        raise SchemaError(f"{path}: a folder with no episode files (*.parquet)")
    recorded = [read_episodes_metadata(file).generator.get(PARTITION_KEY) for file in files]
    if all(p is None for p in recorded):
        return files  # a folder of plain episode files: read in name order
    parts = [p for p in recorded if isinstance(p, dict)]
    if len(parts) != len(recorded):
        odd = files[next(k for k, p in enumerate(recorded) if not isinstance(p, dict))]
        raise SchemaError(f"{path}: {odd.name} is not a part of the same partitioned episode set")
    counts = {p.get("count") for p in parts}
    indices = sorted(p["index"] for p in parts if isinstance(p.get("index"), int))
    if len(counts) != 1 or indices != list(range(len(files))) or counts != {len(files)}:
        expected = (
            max(c for c in counts if isinstance(c, int))
            if any(isinstance(c, int) for c in counts)
            else len(files)
        )
        missing = sorted(set(range(expected)) - set(indices))
        raise SchemaError(
            f"{path}: an incomplete or mixed partitioned episode set: "
            f"{len(files)} file(s) for {expected} part(s)"
            + (f", part(s) {missing[:5]} missing" if missing else "")
            + "; regenerate it"
        )
    return [f for _, f in sorted(zip((p["index"] for p in parts), files, strict=True))]


def _merge_metadata(
    path: Path, files: list[Path], metas: list[EpisodeSetMetadata]
) -> EpisodeSetMetadata:
    def common(meta: EpisodeSetMetadata) -> dict:
        data = meta.to_dict()
        generator = dict(data["generator"])
        generator.pop(PARTITION_KEY, None)
        generator.pop("rejections", None)
        data["generator"] = generator
        data.pop("scenes")
        return data

    first = common(metas[0])
    scenes: dict[str, Any] = {}
    rejections: dict[str, Any] = {}
    for file, meta in zip(files, metas, strict=True):
        if common(meta) != first:
            raise SchemaError(
                f"{path}: {file.name} and {files[0].name} come from different "
                "generation runs (their spec, generator or versions differ)"
            )
        for scene_id, entry in meta.scenes.items():
            if scenes.setdefault(scene_id, entry) != entry:
                raise SchemaError(
                    f"{path}: {file.name} records scene {scene_id!r} with another "
                    "source or sha256 than an earlier file"
                )
        rejections.update(meta.generator.get("rejections") or {})
    generator = dict(metas[0].generator)
    generator.pop(PARTITION_KEY, None)
    if any("rejections" in m.generator for m in metas):
        generator["rejections"] = rejections
    return EpisodeSetMetadata(
        spec=metas[0].spec,
        generator=generator,
        scenes=scenes,
        schema_version=metas[0].schema_version,
        sos_bench_version=metas[0].sos_bench_version,
    )


def read_episodes(path: str | Path) -> tuple[list[Any], EpisodeSetMetadata]:
    """The episodes of the file (or folder), in file order, and its metadata: ``Episode``
    records of a v1 or v2 file, ``TourEpisode`` records of a v3 file."""
    table, metadata = read_episodes_table(path)
    return episodes_from_table(table, path), metadata


def episodes_from_table(table: pa.Table, path: str | Path = "episodes") -> list[Any]:
    """Episode records of the rows of a table as ``read_episodes_table`` returns it."""
    return episodes_from_rows(table.to_pylist(), path)


def episodes_from_rows(
    rows: Iterable[Mapping[str, Any]], path: str | Path = "episodes"
) -> list[Any]:
    """Episode records of rows (dicts, as ``pa.Table.to_pylist`` gives them): a ``TourEpisode``
    of a row of schema v3 (it has ``target_positions``), an ``Episode`` otherwise."""
    episodes: list[Any] = []
    for row in rows:
        try:
            record = TourEpisode if "target_positions" in row else Episode
            episodes.append(record.from_row(row))
        except ValueError as error:
            raise SchemaError(f"{path}: episode_id {row['episode_id']!r}: {error}") from None
    return episodes


def episodes_sha256(path: str | Path) -> str:
    """The ``episodes_sha256`` of an episode set: ``file_sha256`` of a file; of a folder, the
    sha256 of its files' hex digests (64 lowercase ASCII characters each) concatenated in
    partition order (the order their rows are read in)."""
    path = Path(path)
    if not path.is_dir():
        return file_sha256(path)
    digest = hashlib.sha256()
    for file in _ordered_folder_files(path):
        digest.update(file_sha256(file).encode("ascii"))
    return digest.hexdigest()


def _episodes_to_table(
    episodes: list[Episode | TourEpisode], metadata: EpisodeSetMetadata
) -> pa.Table:
    seen: set[str] = set()
    for episode in episodes:
        if not isinstance(episode, (Episode, TourEpisode)):
            raise TypeError(
                f"episodes must be Episode or TourEpisode objects, got {type(episode).__name__}"
            )
        if episode.episode_id in seen:
            raise ValueError(f"duplicate episode_id {episode.episode_id!r}")
        seen.add(episode.episode_id)
        if episode.scene_id not in metadata.scenes:
            raise ValueError(
                f"episode {episode.episode_id!r}: scene_id {episode.scene_id!r} is "
                f"not in metadata.scenes"
            )
    rows = [episode.to_row(metadata.schema_version) for episode in episodes]
    written = file_columns(metadata.schema_version)
    columns = [pa.array([row[f.name] for row in rows], type=f.type) for f in written]
    schema = written.with_metadata({METADATA_KEY: metadata.to_json()})
    return pa.Table.from_arrays(columns, schema=schema)


def _read_metadata(path: Path, schema: pa.Schema) -> EpisodeSetMetadata:
    raw = (schema.metadata or {}).get(METADATA_KEY.encode())
    if raw is None:
        raise SchemaError(
            f"{path}: not an episode file: Parquet metadata key {METADATA_KEY!r} is missing"
        )
    try:
        version = EpisodeSetMetadata.version_of(raw)
        if version not in READABLE_VERSIONS:
            raise SchemaError(
                f"{path}: unknown episode schema_version {version!r}; this sos-bench reads "
                f"schema_version {', '.join(repr(v) for v in READABLE_VERSIONS)}"
            )
        metadata = EpisodeSetMetadata.from_json(raw)
    except ValueError as error:
        raise SchemaError(f"{path}: bad {METADATA_KEY!r} metadata: {error}") from None
    _check_surface_constants(path, metadata)
    return metadata


def _check_surface_constants(path: Path, metadata: EpisodeSetMetadata) -> None:
    """Surface targets are judged with this version's constants (surface.DEFAULT_SURFACE): a
    file sampled with others would have goal sets that the rule does not give; refuse it."""
    from ..surface import DEFAULT_SURFACE

    sampling = metadata.generator.get("sampling")
    recorded = sampling.get("surface") if isinstance(sampling, dict) else None
    expected = DEFAULT_SURFACE.to_dict()
    if recorded is None or recorded == expected:
        return
    if not isinstance(recorded, dict):
        raise SchemaError(f"{path}: metadata generator.sampling.surface is not a mapping")
    differ = sorted(k for k in expected if recorded.get(k) != expected[k]) or ["(extra keys)"]
    raise SchemaError(
        f"{path}: its surface targets were sampled with other constants "
        f"({', '.join(f'{k}={recorded.get(k)!r}' for k in differ)}; this sos-bench uses "
        f"{', '.join(f'{k}={expected.get(k)!r}' for k in differ)}, docs/spec.md section 16); "
        "regenerate it with this version"
    )


def _check_columns(path: Path, schema: pa.Schema, columns: pa.Schema) -> None:
    missing = [name for name in columns.names if name not in schema.names]
    if missing:
        raise SchemaError(f"{path}: missing column(s): {', '.join(missing)}")
    for expected in columns:
        if schema.get_all_field_indices(expected.name) != [schema.get_field_index(expected.name)]:
            raise SchemaError(f"{path}: column {expected.name!r} appears more than once")
        found = schema.field(expected.name).type
        if not found.equals(expected.type):
            raise SchemaError(
                f"{path}: column {expected.name!r} has type {found}, expected {expected.type}"
            )


def _check_values(path: Path, table: pa.Table, metadata: EpisodeSetMetadata) -> None:
    ids = table.column("episode_id").to_pylist()
    names = table.schema.names

    def where(row: int) -> str:
        return f"row {row}" if ids[row] is None else f"episode_id {ids[row]!r}"

    for name in names:
        rows = _null_rows(table.column(name).combine_chunks())
        if rows.size:
            raise SchemaError(f"{path}: column {name!r} is null for {where(int(rows[0]))}")
    tour = metadata.schema_version == TOUR_SCHEMA_VERSION
    for name in TOUR_POLYLINE_COLUMNS if tour else POLYLINE_COLUMNS:
        lengths = pc.list_value_length(table.column(name)).to_numpy()
        empty = np.flatnonzero(lengths < 1)
        if empty.size:
            raise SchemaError(
                f"{path}: column {name!r} is an empty polyline for {where(int(empty[0]))}"
            )
    for name in names:
        column = table.column(name).combine_chunks()
        parents = None
        while pa.types.is_list(column.type) or pa.types.is_fixed_size_list(column.type):
            rows_of = pc.list_parent_indices(column).to_numpy(zero_copy_only=False)
            parents = rows_of if parents is None else parents[rows_of]
            column = pc.list_flatten(column)
        if not pa.types.is_floating(column.type) or len(column) == 0:
            continue
        values = column.to_numpy(zero_copy_only=False)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            row = int(bad[0]) if parents is None else int(parents[bad[0]])
            raise SchemaError(
                f"{path}: {where(row)}: column {name!r} holds the non-finite value "
                f"{values[bad[0]]!r}; every number must be finite"
            )
    if tour:  # the record's own checks (tour_schema.TourEpisode), one line naming the episode
        episodes_from_rows(table.to_pylist(), path)
    else:
        _check_ground_truth(path, table, where)
    seen: set[str] = set()
    for episode_id in ids:
        if episode_id in seen:
            raise SchemaError(f"{path}: duplicate episode_id {episode_id!r}")
        seen.add(episode_id)
    for row, scene_id in enumerate(table.column("scene_id").to_pylist()):
        if scene_id not in metadata.scenes:
            raise SchemaError(
                f"{path}: {where(row)}: scene_id {scene_id!r} is not in the metadata's scenes"
            )


#: Lengths and counts of the ground truth, which are never negative.
NONNEGATIVE_COLUMNS = (
    "euclidean_distance",
    "geodesic_distance",
    "geodesic_ratio",
    "inspection_path_length",
    "navigation_path_length",
    "navigation_visible_length",
)
#: Distances that must agree to this (m): the stored values are computed from the same numbers.
_LENGTH_TOLERANCE = 1e-6


def _polyline(table: pa.Table, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points [P, 2], first point of each row [N], polyline length of each row [N])."""
    column = table.column(name).combine_chunks()
    offsets = column.offsets.to_numpy()
    points = pc.list_flatten(pc.list_flatten(column)).to_numpy(zero_copy_only=False)
    points = points.reshape(-1, 2)
    segments = np.hypot(*np.diff(points, axis=0).T) if len(points) > 1 else np.zeros(0)
    segments = np.append(segments, 0.0)
    segments[offsets[1:-1] - 1] = 0.0  # no segment from one row's last point to the next's first
    cumulative = np.concatenate([[0.0], np.cumsum(segments)])
    lengths = cumulative[offsets[1:] - 1] - cumulative[offsets[:-1]]
    return points, offsets, lengths


def _check_ground_truth(path: Path, table: pa.Table, where: Callable[[int], str]) -> None:
    """The cheap checks of the stored ground truth (no scene needed): lengths and counts
    non-negative, G not empty, each path from the start (the inspection path to the stored
    inspection goal) with the stored length, and the geodesic ratio of the stored distances.
    An edit of one number without the others is refused here."""

    def refuse(row: int, message: str) -> None:
        raise SchemaError(f"{path}: {where(int(row))}: {message}")

    if table.num_rows == 0:
        return
    for name in NONNEGATIVE_COLUMNS:
        values = table.column(name).to_numpy()
        bad = np.flatnonzero(values < 0)
        if bad.size:
            refuse(
                bad[0], f"column {name!r} is negative ({float(values[bad[0]]):.6g}); it is a length"
            )
    cells = table.column("visible_cell_count").to_numpy()
    if (cells < 1).any():
        refuse(
            np.flatnonzero(cells < 1)[0],
            "column 'visible_cell_count' is 0: the target is seen from nowhere (its candidate "
            "set G is empty, e.g. a target inside a wall)",
        )
    start = np.stack(table.column("start_position").to_numpy(zero_copy_only=False))[:, :2]
    goal = np.stack(table.column("inspection_goal").to_numpy(zero_copy_only=False))[:, :2]
    for name, end in (("inspection_path", goal), ("navigation_path", None)):
        points, offsets, lengths = _polyline(table, name)
        off = np.flatnonzero(np.abs(points[offsets[:-1]] - start).max(axis=1) > _LENGTH_TOLERANCE)
        if off.size:
            refuse(off[0], f"column {name!r} does not begin at start_position")
        if end is not None:
            off = np.flatnonzero(np.abs(points[offsets[1:] - 1] - end).max(axis=1) > 1e-6)
            if off.size:
                refuse(off[0], f"column {name!r} does not end at inspection_goal")
        stored_name = f"{name}_length"
        stored = table.column(stored_name).to_numpy()
        off = np.flatnonzero(np.abs(lengths - stored) > _LENGTH_TOLERANCE * (1 + stored))
        if off.size:
            refuse(
                off[0],
                f"column {stored_name!r} is {float(stored[off[0]]):.6g} but its path {name!r} is "
                f"{float(lengths[off[0]]):.6g} m long",
            )
    geodesic = table.column("geodesic_distance").to_numpy()
    euclidean = table.column("euclidean_distance").to_numpy()
    target = np.stack(table.column("target_position").to_numpy(zero_copy_only=False))[:, :2]
    point = (
        np.asarray(table.column("target_kind").to_pylist()) == POINT
        if "target_kind" in table.schema.names
        else np.ones(table.num_rows, dtype=bool)
    )
    floor_distance = np.hypot(*(target - start).T)
    off = np.flatnonzero(point & (np.abs(floor_distance - euclidean) > _LENGTH_TOLERANCE))
    if off.size:
        refuse(
            off[0],
            f"column 'euclidean_distance' is {float(euclidean[off[0]]):.6g}, but start_position "
            f"and target_position are {float(floor_distance[off[0]]):.6g} m apart on the floor "
            "(a target moved without its ground truth?)",
        )
    ratio = table.column("geodesic_ratio").to_numpy()
    with np.errstate(divide="ignore", invalid="ignore"):
        expected = np.where(euclidean > 0, geodesic / euclidean, ratio)
    off = np.flatnonzero(np.abs(expected - ratio) > 1e-9 * (1 + np.abs(ratio)))
    if off.size:
        refuse(
            off[0],
            f"column 'geodesic_ratio' is {float(ratio[off[0]]):.6g}, but geodesic_distance / "
            f"euclidean_distance is {float(expected[off[0]]):.6g}",
        )


def _null_rows(array: pa.Array) -> np.ndarray:
    """Sorted rows of ``array`` holding a null at any depth of nesting."""
    rows = np.flatnonzero(array.is_null().to_numpy(zero_copy_only=False))
    if pa.types.is_list(array.type) or pa.types.is_fixed_size_list(array.type):
        parents = pc.list_parent_indices(array).to_numpy(zero_copy_only=False)
        inner = _null_rows(pc.list_flatten(array))
        rows = np.union1d(rows, parents[inner])
    return rows
