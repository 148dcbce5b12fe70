"""Write and read episode files: one Parquet file per episode set (schema in schema.py).

Writes are atomic (a temporary file beside the target, then os.replace) and deterministic: the
same episodes and metadata give byte-identical files with the same pyarrow version (the file
records pyarrow's version in its `created_by` field). Readers refuse, with ``SchemaError``
naming the file, anything that is not a valid schema-v1 episode file.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Sequence

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from sos_bench.episodes.schema import (EPISODE_SCHEMA, METADATA_KEY, POLYLINE_COLUMNS,
                                       SCHEMA_VERSION, Episode, EpisodeSetMetadata)
from sos_bench.errors import SchemaError
from sos_bench.io_utils import atomic_path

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
)


def write_episodes(path, episodes: Sequence[Episode], metadata: EpisodeSetMetadata) -> None:
    """Write ``episodes`` (in the given order) and ``metadata`` to one Parquet file at ``path``.

    Raises ValueError on a duplicate episode_id, a scene_id missing from ``metadata.scenes``
    or a metadata schema_version other than this writer's; then nothing is written.
    """
    if not isinstance(metadata, EpisodeSetMetadata):
        raise TypeError(f"metadata must be an EpisodeSetMetadata, got {type(metadata).__name__}")
    if metadata.schema_version != SCHEMA_VERSION:
        raise ValueError(f"cannot write schema_version {metadata.schema_version!r}; this writer "
                         f"writes schema_version {SCHEMA_VERSION!r}")
    table = _episodes_to_table(list(episodes), metadata)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, **_WRITE_OPTIONS)


def read_episodes_table(path) -> tuple[pa.Table, EpisodeSetMetadata]:
    """The episode columns (exactly ``EPISODE_SCHEMA``, extra columns dropped) and metadata."""
    path = Path(path)
    if not path.exists():
        raise SchemaError(f"{path}: episode file not found")
    if not path.is_file():
        raise SchemaError(f"{path}: not a file")
    try:
        with pq.ParquetFile(path) as parquet:
            schema = parquet.schema_arrow
            metadata = _read_metadata(path, schema)
            _check_columns(path, schema)
            table = parquet.read(columns=EPISODE_SCHEMA.names, use_threads=False)
    except (pa.ArrowException, OSError) as error:
        raise SchemaError(f"{path}: not a readable Parquet file ({error})") from None
    table = table.select(EPISODE_SCHEMA.names)
    _check_values(path, table, metadata)
    return table.cast(EPISODE_SCHEMA), metadata


def read_episodes(path) -> tuple[list[Episode], EpisodeSetMetadata]:
    """The episodes of the file, in file order, and its metadata."""
    table, metadata = read_episodes_table(path)
    episodes = []
    for row in table.to_pylist():
        try:
            episodes.append(Episode.from_row(row))
        except ValueError as error:
            raise SchemaError(f"{path}: episode_id {row['episode_id']!r}: {error}") from None
    return episodes, metadata


def file_sha256(path) -> str:
    """Hex sha256 digest of the file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _episodes_to_table(episodes: list, metadata: EpisodeSetMetadata) -> pa.Table:
    seen = set()
    for episode in episodes:
        if not isinstance(episode, Episode):
            raise TypeError(f"episodes must be Episode objects, got {type(episode).__name__}")
        if episode.episode_id in seen:
            raise ValueError(f"duplicate episode_id {episode.episode_id!r}")
        seen.add(episode.episode_id)
        if episode.scene_id not in metadata.scenes:
            raise ValueError(f"episode {episode.episode_id!r}: scene_id {episode.scene_id!r} is "
                             f"not in metadata.scenes")
    rows = [episode.to_row() for episode in episodes]
    columns = [pa.array([row[f.name] for row in rows], type=f.type) for f in EPISODE_SCHEMA]
    schema = EPISODE_SCHEMA.with_metadata({METADATA_KEY: metadata.to_json()})
    return pa.Table.from_arrays(columns, schema=schema)


def _read_metadata(path: Path, schema: pa.Schema) -> EpisodeSetMetadata:
    raw = (schema.metadata or {}).get(METADATA_KEY.encode())
    if raw is None:
        raise SchemaError(f"{path}: not an episode file: Parquet metadata key {METADATA_KEY!r} "
                          f"is missing")
    try:
        version = EpisodeSetMetadata.version_of(raw)
        if version != SCHEMA_VERSION:
            raise SchemaError(f"{path}: unknown episode schema_version {version!r}; this "
                              f"sos-bench reads schema_version {SCHEMA_VERSION!r}")
        return EpisodeSetMetadata.from_json(raw)
    except ValueError as error:
        raise SchemaError(f"{path}: bad {METADATA_KEY!r} metadata: {error}") from None


def _check_columns(path: Path, schema: pa.Schema) -> None:
    missing = [name for name in EPISODE_SCHEMA.names if name not in schema.names]
    if missing:
        raise SchemaError(f"{path}: missing column(s): {', '.join(missing)}")
    for expected in EPISODE_SCHEMA:
        if schema.get_all_field_indices(expected.name) != [schema.get_field_index(expected.name)]:
            raise SchemaError(f"{path}: column {expected.name!r} appears more than once")
        found = schema.field(expected.name).type
        if not found.equals(expected.type):
            raise SchemaError(f"{path}: column {expected.name!r} has type {found}, expected "
                              f"{expected.type}")


def _check_values(path: Path, table: pa.Table, metadata: EpisodeSetMetadata) -> None:
    ids = table.column("episode_id").to_pylist()

    def where(row: int) -> str:
        return f"row {row}" if ids[row] is None else f"episode_id {ids[row]!r}"

    for name in EPISODE_SCHEMA.names:
        rows = _null_rows(table.column(name).combine_chunks())
        if rows.size:
            raise SchemaError(f"{path}: column {name!r} is null for {where(int(rows[0]))}")
    for name in POLYLINE_COLUMNS:
        lengths = pc.list_value_length(table.column(name)).to_numpy()
        empty = np.flatnonzero(lengths < 1)
        if empty.size:
            raise SchemaError(f"{path}: column {name!r} is an empty polyline for "
                              f"{where(int(empty[0]))}")
    seen = set()
    for episode_id in ids:
        if episode_id in seen:
            raise SchemaError(f"{path}: duplicate episode_id {episode_id!r}")
        seen.add(episode_id)
    for row, scene_id in enumerate(table.column("scene_id").to_pylist()):
        if scene_id not in metadata.scenes:
            raise SchemaError(f"{path}: {where(row)}: scene_id {scene_id!r} is not in the "
                              f"metadata's scenes")


def _null_rows(array: pa.Array) -> np.ndarray:
    """Sorted rows of ``array`` holding a null at any depth of nesting."""
    rows = np.flatnonzero(array.is_null().to_numpy(zero_copy_only=False))
    if pa.types.is_list(array.type) or pa.types.is_fixed_size_list(array.type):
        parents = pc.list_parent_indices(array).to_numpy(zero_copy_only=False)
        inner = _null_rows(pc.list_flatten(array))
        rows = np.union1d(rows, parents[inner])
    return rows
