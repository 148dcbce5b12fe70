"""Episodes: the record of one inspection task (schema.py) and episode files on disk (io.py)."""

from sos_bench.episodes.io import file_sha256, read_episodes, read_episodes_table, write_episodes
from sos_bench.episodes.schema import (
    EPISODE_SCHEMA,
    METADATA_KEY,
    SCHEMA_DOC,
    SCHEMA_VERSION,
    Episode,
    EpisodeSetMetadata,
)

__all__ = [
    "EPISODE_SCHEMA",
    "METADATA_KEY",
    "SCHEMA_DOC",
    "SCHEMA_VERSION",
    "Episode",
    "EpisodeSetMetadata",
    "file_sha256",
    "read_episodes",
    "read_episodes_table",
    "write_episodes",
]
