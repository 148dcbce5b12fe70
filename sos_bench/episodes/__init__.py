"""Episodes: the record of one inspection task (schema.py), of one inspection round of several
targets (tour_schema.py), and episode files on disk (io.py)."""

from sos_bench.episodes.io import file_sha256, read_episodes, read_episodes_table, write_episodes
from sos_bench.episodes.schema import (
    EPISODE_SCHEMA,
    METADATA_KEY,
    SCHEMA_DOC,
    SCHEMA_VERSION,
    Episode,
    EpisodeSetMetadata,
)
from sos_bench.episodes.tour_schema import TOUR_SCHEMA_VERSION, TourEpisode

__all__ = [
    "EPISODE_SCHEMA",
    "METADATA_KEY",
    "SCHEMA_DOC",
    "SCHEMA_VERSION",
    "TOUR_SCHEMA_VERSION",
    "Episode",
    "EpisodeSetMetadata",
    "TourEpisode",
    "file_sha256",
    "read_episodes",
    "read_episodes_table",
    "write_episodes",
]
