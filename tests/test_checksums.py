"""Episode files (and trajectories files) carry Parquet page checksums, and every read verifies
them: a corrupted byte is a one-line error naming the file, never a new number (issue 28).
Pages without a checksum (files written before this) read as before."""

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from cli_checks import one_line_error
from click.testing import CliRunner

from sos_bench.cli import main
from sos_bench.datasets import load_recipe
from sos_bench.episodes import io
from sos_bench.episodes.io import read_episodes, read_episodes_table, write_episodes
from sos_bench.errors import SchemaError
from sos_bench.results import ResultsError, read_trajectories, write_trajectories

DATASETS = ("sos-procedural-v1", "sos-procedural-v2", "sos-real-v1", "sos-surface-v1")
CORRUPTED = "does not match its checksum"


def _split(dataset: str) -> Path:
    return load_recipe(dataset).split("test").committed_path


def _chunk_ends(path: Path) -> list[tuple[str, int]]:
    """(column, offset of its column chunk's last byte) for every column chunk: the last byte
    of the last page's payload (page headers come before their payloads)."""
    meta = pq.read_metadata(path)
    ends = []
    for g in range(meta.num_row_groups):
        for c in range(meta.num_columns):
            chunk = meta.row_group(g).column(c)
            start = chunk.dictionary_page_offset or chunk.data_page_offset
            ends.append((chunk.path_in_schema, start + chunk.total_compressed_size - 1))
    return ends


def _flipped(source: Path, out: Path, offset: int) -> Path:
    data = bytearray(source.read_bytes())
    data[offset] ^= 0xFF
    out.write_bytes(bytes(data))
    return out


def _without_checksums(source: Path, out: Path) -> Path:
    """The episode file as sos-bench wrote it before checksums (the same options but one)."""
    episodes, meta = read_episodes(source)
    options = {k: v for k, v in io._WRITE_OPTIONS.items() if k != "write_page_checksum"}
    pq.write_table(io._checked_table(episodes, meta), out, **options)
    return out


@pytest.mark.parametrize("dataset", DATASETS)
def test_every_page_of_the_committed_splits_carries_a_checksum(tmp_path, dataset):
    """One flipped byte in the payload of any column chunk is reported as a checksum mismatch
    of that file (the chunk's last page fails its CRC), column by column."""
    split = _split(dataset)
    ends = _chunk_ends(split)
    assert len(ends) >= 17  # every column of schema v1 (v2 adds two)
    for k, (column, offset) in enumerate(ends):
        bad = _flipped(split, tmp_path / f"{k}.parquet", offset)
        with pytest.raises(OSError, match="CRC checksum verification failed"):
            pq.read_table(bad, columns=[column.split(".")[0]], page_checksum_verification=True)
        with pytest.raises(SchemaError, match=CORRUPTED) as error:
            read_episodes_table(bad)
        assert str(error.value).startswith(f"{bad}: corrupted")


def test_a_corrupted_byte_that_would_change_a_value_is_an_error(tmp_path):
    """Some flipped byte of the committed split reads, unverified, as a table with other values
    and no error at all (zstd has no checksum of its own); with the checksums it is refused."""
    split = _split("sos-procedural-v1")
    original = pq.read_table(split)
    meta = pq.read_metadata(split)
    chunk = meta.row_group(0).column(meta.schema.names.index("geodesic_distance"))
    start = chunk.dictionary_page_offset or chunk.data_page_offset
    silent = None
    for offset in range(start + chunk.total_compressed_size - 1, start, -1):
        bad = _flipped(split, tmp_path / "bad.parquet", offset)
        try:
            table = pq.read_table(bad)
        except (OSError, pa.ArrowException):
            continue
        if not table.equals(original):
            silent = bad
            break
    assert silent is not None, "no silent corruption found: the test shows nothing"
    with pytest.raises(SchemaError, match=CORRUPTED):
        read_episodes(silent)


def test_the_cli_reports_a_corrupted_episode_file_in_one_line(tmp_path):
    split = _split("sos-procedural-v1")
    _, offset = _chunk_ends(split)[3]
    bad = _flipped(split, tmp_path / "corrupted.parquet", offset)
    result = CliRunner().invoke(main, ["stats", str(bad)])
    one_line_error(result, str(bad), CORRUPTED)


def test_written_episode_files_carry_checksums_and_read_back(tmp_path):
    episodes, meta = read_episodes(_split("sos-real-v1"))
    out = tmp_path / "written.parquet"
    write_episodes(out, episodes[:40], meta)
    assert read_episodes(out) == (episodes[:40], meta)
    for k, (_, offset) in enumerate(_chunk_ends(out)):
        with pytest.raises(SchemaError, match=CORRUPTED):
            read_episodes_table(_flipped(out, tmp_path / f"{k}.parquet", offset))
    # the bytes the writer gives are those of io.episodes_to_bytes (one writer)
    assert io.episodes_to_bytes(episodes[:40], meta) == out.read_bytes()


@pytest.mark.parametrize("dataset", ["sos-procedural-v1", "sos-surface-v1"])
def test_a_file_without_checksums_still_reads(tmp_path, dataset):
    """Files of earlier versions have no page checksums: verification passes their pages, and
    they read as the same rows (the committed splits without checksums are their old bytes)."""
    split = _split(dataset)
    old = _without_checksums(split, tmp_path / "old.parquet")
    assert old.stat().st_size < split.stat().st_size  # 4 bytes of CRC per page fewer
    table, meta = read_episodes_table(old)
    committed, committed_meta = read_episodes_table(split)
    assert table.equals(committed) and meta == committed_meta
    result = CliRunner().invoke(main, ["stats", str(old)])
    assert result.exit_code == 0, result.output


def test_trajectories_files_carry_checksums(tmp_path):
    poses = np.arange(3 * 40, dtype=float).reshape(40, 3)
    path = write_trajectories(
        tmp_path / "r.json", [("e1", "cs", poses.tolist()), ("e2", "ncns", poses.tolist())]
    )
    assert read_trajectories(path)[("e1", "cs")].tolist() == poses.tolist()
    for k, (_, offset) in enumerate(_chunk_ends(path)):
        bad = _flipped(path, tmp_path / f"{k}.trajectories.parquet", offset)
        with pytest.raises(ResultsError, match="CRC checksum verification failed") as error:
            read_trajectories(bad)
        assert str(error.value).startswith(str(bad))
