"""Episode files: round trip, determinism, atomicity and every refusal of the readers."""

import hashlib
import json

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

from sos_bench import __version__
from sos_bench.episodes import (
    EPISODE_SCHEMA,
    METADATA_KEY,
    SCHEMA_DOC,
    SCHEMA_VERSION,
    Episode,
    EpisodeSetMetadata,
    file_sha256,
    read_episodes,
    read_episodes_table,
    write_episodes,
)
from sos_bench.errors import SchemaError, SosBenchError
from sos_bench.spec import Spec

FIELD_ORDER = [
    "episode_id",
    "scene_id",
    "split",
    "start_position",
    "start_yaw",
    "target_position",
    "euclidean_distance",
    "geodesic_distance",
    "geodesic_ratio",
    "inspection_goal",
    "inspection_path",
    "inspection_path_length",
    "navigation_path",
    "navigation_path_length",
    "navigation_visible_length",
    "visible_cell_count",
    "seed",
]


def _polyline_length(path: np.ndarray) -> float:
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


def make_episode(i: int, scene_id: str = "room_a", **changes) -> Episode:
    """Episode i, its ground truth consistent as read_episodes checks it: paths from the start,
    stored lengths those of the paths, the Euclidean distance that of start and target."""
    k = i + 1  # polylines of different lengths, starting at the start position
    path = np.stack([np.linspace(0.5 * i, 3.0, k + 1), np.linspace(1.0, 2.0 + i, k + 1)], axis=1)
    navigation = np.vstack([path, [[3.0, 2.5 + i]]])
    euclidean = float(np.hypot(3.0 - 0.5 * i, 1.0 + i))
    geodesic = _polyline_length(navigation)
    fields = dict(
        episode_id=f"ep-{i:03d}",
        scene_id=scene_id,
        split="val",
        start_position=[0.5 * i, 1.0, 0.25],
        start_yaw=0.1 * i - 1.0,
        target_position=[3.0, 2.0 + i, 1.2],
        euclidean_distance=euclidean,
        geodesic_distance=geodesic,
        geodesic_ratio=geodesic / euclidean,
        inspection_goal=[path[-1, 0], path[-1, 1], 0.25],
        inspection_path=path,
        inspection_path_length=_polyline_length(path),
        navigation_path=navigation,
        navigation_path_length=geodesic,
        navigation_visible_length=0.5 * i,
        visible_cell_count=100 + i,
        seed=2**40 + i,
    )
    fields.update(changes)
    return Episode(**fields)


def make_metadata(**changes) -> EpisodeSetMetadata:
    fields = dict(
        spec=Spec(sensor_range=4.0, target_height_min=0.6),
        generator={"episodes_per_scene": 3, "min_geodesic_ratio": 1.1, "seed": 7},
        scenes={
            "room_a": {"source": "procedural:room_a", "sha256": "a" * 64},
            "room_b": {"source": "scenes/room_b.glb", "sha256": "b" * 64},
        },
    )
    fields.update(changes)
    return EpisodeSetMetadata(**fields)


@pytest.fixture
def episodes():
    return [make_episode(0), make_episode(1, scene_id="room_b"), make_episode(2)]


@pytest.fixture
def written(tmp_path, episodes):
    path = tmp_path / "val.parquet"
    write_episodes(path, episodes, make_metadata())
    return path


def write_raw(path, table: pa.Table, metadata_json=None) -> None:
    """Write ``table`` as Parquet, bypassing write_episodes, with the given sos_bench JSON."""
    meta = None if metadata_json is None else {METADATA_KEY: metadata_json}
    pq.write_table(table.replace_schema_metadata(meta), path)


def valid_table(path) -> pa.Table:
    return read_episodes_table(path)[0]


# --- the record ----------------------------------------------------------------------------------


def test_episode_fields_and_schema_columns_are_the_fixed_names_in_order():
    from dataclasses import fields

    # schema v2's surface columns come after v1's, which keep their names and order
    assert [f.name for f in fields(Episode)] == [*FIELD_ORDER, "target_kind", "target_normal"]
    assert EPISODE_SCHEMA.names == FIELD_ORDER
    assert sorted(SCHEMA_DOC) == sorted(FIELD_ORDER)
    assert all(isinstance(text, str) and text for text in SCHEMA_DOC.values())
    assert SCHEMA_VERSION == "1"


def test_schema_types_are_fixed_size_vectors_and_pair_polylines():
    vec3 = pa.list_(pa.float64(), 3)
    poly = pa.list_(pa.list_(pa.float64(), 2))
    assert EPISODE_SCHEMA.field("start_position").type == vec3
    assert EPISODE_SCHEMA.field("inspection_goal").type == vec3
    assert EPISODE_SCHEMA.field("navigation_path").type == poly
    assert EPISODE_SCHEMA.field("seed").type == pa.int64()
    assert EPISODE_SCHEMA.field("visible_cell_count").type == pa.int64()
    assert EPISODE_SCHEMA.field("episode_id").type == pa.string()
    assert not any(f.nullable for f in EPISODE_SCHEMA)


def test_episode_holds_read_only_float_arrays_and_plain_scalars():
    e = make_episode(2)
    assert e.start_position.dtype == np.float64 and e.start_position.shape == (3,)
    assert e.inspection_path.shape == (4, 2)
    with pytest.raises(ValueError):
        e.inspection_path[0, 0] = 9.0
    assert type(e.seed) is int and type(e.start_yaw) is float
    assert make_episode(2) == e and make_episode(1) != e


@pytest.mark.parametrize(
    "field, value",
    [
        ("start_position", [1.0, 2.0]),
        ("target_position", [[1.0, 2.0, 3.0]]),
        ("inspection_goal", None),
        ("inspection_path", np.zeros((0, 2))),
        ("inspection_path", np.zeros((3, 3))),
        ("navigation_path", [0.0, 1.0]),
        ("episode_id", ""),
        ("scene_id", 3),
        ("seed", 1.5),
        ("visible_cell_count", True),
        ("seed", 2**63),
        ("start_yaw", "north"),
    ],
)
def test_episode_refuses_bad_shapes_and_types(field, value):
    with pytest.raises(ValueError, match=field):
        make_episode(1, **{field: value})


def test_to_row_and_from_row_round_trip():
    e = make_episode(3)
    row = e.to_row()
    assert list(row) == FIELD_ORDER
    assert row["inspection_path"] == e.inspection_path.tolist()
    assert Episode.from_row({**row, "future_column": 1}) == e
    with pytest.raises(ValueError, match="seed"):
        Episode.from_row({k: v for k, v in row.items() if k != "seed"})


def test_metadata_json_is_sorted_compact_and_round_trips():
    meta = make_metadata(generator={"b": (1, 2), "a": np.float64(0.5), "n": np.int64(4)})
    text = meta.to_json()
    data = json.loads(text)
    assert text == json.dumps(data, sort_keys=True, separators=(",", ":"))
    assert data["schema_version"] == "1" and data["sos_bench_version"] == __version__
    assert data["spec"]["target_height_min"] == 0.6 and "target_height_max" in data["spec"]
    assert data["generator"] == {"a": 0.5, "b": [1, 2], "n": 4}
    assert EpisodeSetMetadata.from_json(text) == meta
    with pytest.raises(ValueError, match="sha256"):
        make_metadata(scenes={"room_a": {"source": "x"}})


# --- round trip ----------------------------------------------------------------------------------


def test_round_trip_gives_equal_episodes_and_metadata(written, episodes):
    back, meta = read_episodes(written)
    assert back == episodes
    assert meta == make_metadata()
    for e in back:
        assert e.start_position.dtype == np.float64 and e.start_position.shape == (3,)
        assert e.navigation_path.dtype == np.float64 and e.navigation_path.shape[1] == 2
        assert type(e.visible_cell_count) is int and type(e.seed) is int
        assert type(e.geodesic_ratio) is float and type(e.episode_id) is str
    assert back[0].seed == 2**40  # int64 beyond float precision survives


def test_empty_episode_set_round_trips(tmp_path):
    path = tmp_path / "empty.parquet"
    write_episodes(path, [], make_metadata())
    back, meta = read_episodes(path)
    assert back == [] and meta == make_metadata()


def test_file_arrow_schema_and_physical_columns_match_episode_schema(written):
    assert pq.read_schema(written).remove_metadata() == EPISODE_SCHEMA
    stored = pq.read_schema(written).metadata[METADATA_KEY.encode()]
    assert stored == make_metadata().to_json().encode()
    physical = pq.ParquetFile(written).schema
    by_path = {physical.column(i).path: physical.column(i) for i in range(len(physical))}
    assert by_path["episode_id"].physical_type == "BYTE_ARRAY"
    assert by_path["start_yaw"].physical_type == "DOUBLE"
    assert by_path["seed"].physical_type == "INT64"
    assert by_path["visible_cell_count"].physical_type == "INT64"
    assert "start_position.list.element" in by_path
    assert by_path["inspection_path.list.element.list.element"].physical_type == "DOUBLE"
    assert len(by_path) == len(EPISODE_SCHEMA)
    raw_meta = pq.ParquetFile(written).metadata.metadata
    assert not any(key.startswith(b"pandas") for key in raw_meta)


def test_read_table_has_exactly_the_episode_schema(written, episodes):
    table, meta = read_episodes_table(written)
    assert table.schema == EPISODE_SCHEMA and table.schema.metadata is None
    assert table.column("episode_id").to_pylist() == [e.episode_id for e in episodes]
    assert table.num_rows == 3 and meta == make_metadata()


def test_pandas_reads_the_file(written, episodes):
    df = pd.read_parquet(written)
    assert list(df.columns) == FIELD_ORDER
    assert df["episode_id"].tolist() == [e.episode_id for e in episodes]
    assert df["seed"].dtype == np.int64
    np.testing.assert_array_equal(
        np.asarray(df["start_position"].iloc[1]), episodes[1].start_position
    )
    assert [Episode.from_row(row) for _, row in df.iterrows()] == episodes


def test_pyarrow_dataset_reads_the_file(written):
    table = ds.dataset(written, format="parquet").to_table()
    assert table.schema.remove_metadata() == EPISODE_SCHEMA
    assert table.equals(valid_table(written))


# --- determinism ---------------------------------------------------------------------------------


def test_same_inputs_give_identical_bytes(tmp_path, episodes):
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    write_episodes(a, episodes, make_metadata())
    write_episodes(
        b,
        [make_episode(0), make_episode(1, scene_id="room_b"), make_episode(2)],
        make_metadata(generator={"seed": 7, "min_geodesic_ratio": 1.1, "episodes_per_scene": 3}),
    )
    assert a.read_bytes() == b.read_bytes()
    assert file_sha256(a) == file_sha256(b)


def test_row_order_changes_the_bytes_and_is_kept(tmp_path, episodes):
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    write_episodes(a, episodes, make_metadata())
    write_episodes(b, episodes[::-1], make_metadata())
    assert a.read_bytes() != b.read_bytes()
    assert read_episodes(b)[0] == episodes[::-1]


def test_file_sha256_is_the_digest_of_the_bytes(written):
    assert file_sha256(written) == hashlib.sha256(written.read_bytes()).hexdigest()
    assert len(file_sha256(written)) == 64


# --- atomicity -----------------------------------------------------------------------------------


class ExplodingList(list):
    def __iter__(self):
        yield make_episode(0)
        raise RuntimeError("generator died")


def test_failed_iteration_leaves_no_file_and_no_temp(tmp_path):
    path = tmp_path / "out.parquet"
    with pytest.raises(RuntimeError, match="generator died"):
        write_episodes(path, ExplodingList(), make_metadata())
    assert list(tmp_path.iterdir()) == []


def test_failed_write_keeps_the_existing_file_and_leaves_no_temp(tmp_path, written, monkeypatch):
    before = written.read_bytes()
    real_write_table = pq.write_table

    def half_write(table, where, **kwargs):
        real_write_table(table.slice(0, 1), where, **kwargs)  # some bytes on disk, then fail
        raise OSError("disk full")

    monkeypatch.setattr(pq, "write_table", half_write)
    with pytest.raises(SosBenchError, match=r"cannot write it \(disk full"):  # OutputError
        write_episodes(written, [make_episode(5)], make_metadata())
    assert written.read_bytes() == before
    assert list(tmp_path.iterdir()) == [written]


def test_failed_iteration_keeps_the_existing_file(written):
    before = written.read_bytes()
    with pytest.raises(RuntimeError):
        write_episodes(written, ExplodingList(), make_metadata())
    assert written.read_bytes() == before
    assert list(written.parent.iterdir()) == [written]


# --- refusals on write ---------------------------------------------------------------------------


def test_duplicate_episode_ids_are_refused_and_nothing_is_written(tmp_path):
    path = tmp_path / "dup.parquet"
    with pytest.raises(ValueError, match="ep-001"):
        write_episodes(path, [make_episode(0), make_episode(1), make_episode(1)], make_metadata())
    assert not path.exists()


def test_episode_of_an_unlisted_scene_is_refused(tmp_path):
    path = tmp_path / "x.parquet"
    with pytest.raises(ValueError, match="room_z"):
        write_episodes(path, [make_episode(0, scene_id="room_z")], make_metadata())
    assert not path.exists()


def test_other_schema_version_is_not_written(tmp_path):
    with pytest.raises(ValueError, match="'2'"):
        write_episodes(tmp_path / "x.parquet", [make_episode(0)], make_metadata(schema_version="2"))


# --- refusals on read ----------------------------------------------------------------------------


def test_missing_file_is_refused(tmp_path):
    with pytest.raises(SchemaError, match=r"nothere\.parquet.*not found"):
        read_episodes(tmp_path / "nothere.parquet")


def test_non_parquet_file_is_refused(tmp_path):
    path = tmp_path / "notes.parquet"
    path.write_text("episode_id,scene_id\nep-0,room_a\n")
    with pytest.raises(SchemaError, match=r"notes\.parquet.*Parquet"):
        read_episodes(path)


def test_parquet_without_sos_bench_metadata_is_refused(tmp_path, written):
    path = tmp_path / "plain.parquet"
    write_raw(path, valid_table(written), None)
    with pytest.raises(SchemaError, match=r"plain\.parquet.*'sos_bench'.*missing"):
        read_episodes(path)


def test_bad_metadata_json_is_refused(tmp_path, written):
    path = tmp_path / "badjson.parquet"
    write_raw(path, valid_table(written), "{not json")
    with pytest.raises(SchemaError, match=r"badjson\.parquet.*JSON"):
        read_episodes(path)


def test_unknown_schema_version_is_refused_naming_both_versions(tmp_path, written):
    path = tmp_path / "future.parquet"
    data = json.loads(make_metadata().to_json())
    data["schema_version"] = "7"
    write_raw(path, valid_table(written), json.dumps(data))
    with pytest.raises(SchemaError, match=r"future\.parquet.*'7'.*'1'"):
        read_episodes(path)


def test_missing_column_is_refused_naming_it(tmp_path, written):
    path = tmp_path / "short.parquet"
    table = valid_table(written)
    write_raw(path, table.drop_columns(["geodesic_ratio"]), make_metadata().to_json())
    with pytest.raises(SchemaError, match=r"short\.parquet.*missing column.*geodesic_ratio"):
        read_episodes(path)


@pytest.mark.parametrize(
    "column, new_type, found",
    [
        ("seed", pa.float64(), "double"),
        ("start_position", pa.list_(pa.float64()), "list<"),
        ("inspection_path", pa.list_(pa.list_(pa.float32(), 2)), "float"),
        ("episode_id", pa.large_string(), "large_string"),
    ],
)
def test_mistyped_column_is_refused_naming_it_with_both_types(
    tmp_path, written, column, new_type, found
):
    path = tmp_path / "typed.parquet"
    table = valid_table(written)
    index = table.schema.get_field_index(column)
    table = table.set_column(index, column, table.column(column).cast(new_type))
    write_raw(path, table, make_metadata().to_json())
    expected = str(EPISODE_SCHEMA.field(column).type)
    with pytest.raises(SchemaError) as info:
        read_episodes(path)
    message = str(info.value)
    assert "typed.parquet" in message and repr(column) in message
    assert found in message and f"expected {expected}" in message


def nullable(table: pa.Table) -> pa.Table:
    return table.cast(pa.schema([pa.field(f.name, f.type) for f in table.schema]))


def test_null_scalar_is_refused_naming_column_and_episode(tmp_path, written):
    path = tmp_path / "nulls.parquet"
    table = nullable(valid_table(written))
    values = table.column("geodesic_distance").to_pylist()
    values[1] = None
    table = table.set_column(7, "geodesic_distance", pa.array(values, pa.float64()))
    write_raw(path, table, make_metadata().to_json())
    for read in (read_episodes, read_episodes_table):
        with pytest.raises(SchemaError, match=r"nulls\.parquet.*'geodesic_distance'.*'ep-001'"):
            read(path)


def test_null_inside_a_polyline_is_refused(tmp_path, written):
    path = tmp_path / "nested.parquet"
    table = nullable(valid_table(written))
    paths = table.column("navigation_path").to_pylist()
    paths[2][1][0] = None  # a null coordinate (a null pair is unreadable to pyarrow itself)
    index = table.schema.get_field_index("navigation_path")
    table = table.set_column(
        index, "navigation_path", pa.array(paths, EPISODE_SCHEMA.field("navigation_path").type)
    )
    write_raw(path, table, make_metadata().to_json())
    with pytest.raises(SchemaError, match=r"nested\.parquet.*'navigation_path'.*'ep-002'"):
        read_episodes_table(path)


def test_null_episode_id_is_refused_naming_the_row(tmp_path, written):
    path = tmp_path / "noid.parquet"
    table = nullable(valid_table(written))
    table = table.set_column(0, "episode_id", pa.array(["ep-000", None, "ep-002"], pa.string()))
    write_raw(path, table, make_metadata().to_json())
    with pytest.raises(SchemaError, match=r"noid\.parquet.*'episode_id'.*row 1"):
        read_episodes_table(path)


def test_empty_polyline_in_the_file_is_refused(tmp_path, written):
    path = tmp_path / "empty_path.parquet"
    table = valid_table(written)
    paths = table.column("inspection_path").to_pylist()
    paths[0] = []
    index = table.schema.get_field_index("inspection_path")
    table = table.set_column(
        index, "inspection_path", pa.array(paths, EPISODE_SCHEMA.field("inspection_path").type)
    )
    write_raw(path, table, make_metadata().to_json())
    for read in (read_episodes, read_episodes_table):
        with pytest.raises(SchemaError, match=r"empty_path\.parquet.*'inspection_path'.*'ep-000'"):
            read(path)


def test_duplicate_ids_in_the_file_are_refused(tmp_path, written):
    path = tmp_path / "dupfile.parquet"
    table = valid_table(written)
    table = table.set_column(0, "episode_id", pa.array(["ep-000", "ep-001", "ep-000"], pa.string()))
    write_raw(path, table, make_metadata().to_json())
    with pytest.raises(SchemaError, match=r"dupfile\.parquet.*duplicate.*'ep-000'"):
        read_episodes(path)


def test_scene_missing_from_the_metadata_is_refused(tmp_path, written):
    path = tmp_path / "noscene.parquet"
    meta = make_metadata(scenes={"room_a": {"source": "procedural:room_a", "sha256": "a" * 64}})
    write_raw(path, valid_table(written), meta.to_json())
    with pytest.raises(SchemaError, match=r"noscene\.parquet.*'ep-001'.*'room_b'"):
        read_episodes(path)


def test_extra_columns_are_ignored(tmp_path, written, episodes):
    path = tmp_path / "extra.parquet"
    table = valid_table(written)
    table = table.append_column("difficulty", pa.array(["easy", "hard", "easy"]))
    write_raw(path, table, make_metadata().to_json())
    back, meta = read_episodes(path)
    assert back == episodes and meta == make_metadata()
    assert read_episodes_table(path)[0].schema == EPISODE_SCHEMA


def test_the_spec_column_table_names_the_types_the_files_have():
    """docs/spec.md section 9 gives each column's type as a reader of the file sees it (list
    children are `element`, Parquet's name, in the files), for the committed split."""
    import re
    from pathlib import Path

    from sos_bench.datasets import load_recipe

    text = (Path(__file__).resolve().parents[1] / "docs" / "spec.md").read_text()
    documented = dict(re.findall(r"^\| `(\w+)` \| `([^`]+)` \|", text, flags=re.M))
    schema = pq.read_schema(load_recipe("sos-procedural-v1").split("test").committed_path)
    assert {name: documented.get(name) for name in schema.names} == {
        field.name: str(field.type) for field in schema
    }
