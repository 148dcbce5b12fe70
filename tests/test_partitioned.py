"""Partitioned episode sets: a folder of one Parquet file per scene, atomic, read as one dataset."""

import hashlib
import shutil

import duckdb
import pandas as pd
import polars as pl
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from sos_bench.cli import main
from sos_bench.episodes import EPISODE_SCHEMA, file_sha256, read_episodes, read_episodes_table
from sos_bench.episodes.generate import generate_episode_set, scene_jobs
from sos_bench.episodes.io import (
    PARTITION_KEY,
    episode_folder_files,
    episodes_sha256,
    write_episode_folder,
)
from sos_bench.episodes.sampling import SamplingParameters
from sos_bench.errors import SchemaError, SosBenchError
from sos_bench.evaluate import EvaluationRequest, evaluate

SCENES = ["procedural:3", "procedural:11"]


def jobs():
    return scene_jobs(SCENES, 4, seed=7, split="custom", params=SamplingParameters())


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    """The same episode set as one file and as a folder."""
    root = tmp_path_factory.mktemp("part")
    generate_episode_set(
        jobs(),
        root / "eps.parquet",
        workers=1,
        progress=False,
        generator_info={"split": "custom", "seed": 7},
    )
    report = generate_episode_set(
        jobs(),
        root / "eps",
        workers=2,
        progress=False,
        generator_info={"split": "custom", "seed": 7},
    )
    return root / "eps.parquet", root / "eps", report


def test_folder_holds_one_file_per_scene_in_scene_order(both):
    _, folder, report = both
    assert report.episodes == 8 and report.scenes == 2
    assert sorted(p.name for p in folder.iterdir()) == [
        "00000-procedural-3.parquet",
        "00001-procedural-11.parquet",
    ]
    assert sorted(p.name for p in folder.parent.iterdir()) == ["eps", "eps.parquet"]  # no temp
    for k, (file, scene_id) in enumerate(
        zip(episode_folder_files(folder), ["procedural-3", "procedural-11"], strict=True)
    ):
        episodes, meta = read_episodes(file)  # each part is a complete episode file
        assert list(meta.scenes) == [scene_id] and {e.scene_id for e in episodes} == {scene_id}
        assert meta.generator[PARTITION_KEY] == {"index": k, "count": 2}
        assert list(meta.generator["rejections"]) == [scene_id]
        assert meta.generator["episodes_per_scene"] == 4 and meta.generator["seed"] == 7


def test_folder_reads_as_the_single_file(both):
    single, folder, _ = both
    assert read_episodes(folder) == read_episodes(single)
    table, meta = read_episodes_table(folder)
    table1, meta1 = read_episodes_table(single)
    assert table.schema == EPISODE_SCHEMA and table.equals(table1) and meta == meta1
    assert PARTITION_KEY not in meta.generator


def test_pyarrow_dataset_reads_the_folder(both):
    single, folder, _ = both
    table = ds.dataset(folder, format="parquet").to_table()
    assert table.schema.remove_metadata() == EPISODE_SCHEMA
    assert table.num_rows == 8
    assert table.equals(pq.read_table(single).cast(table.schema))
    assert table.column("scene_id").to_pylist() == ["procedural-3"] * 4 + ["procedural-11"] * 4


def test_pandas_reads_the_folder(both):
    single, folder, _ = both
    df = pd.read_parquet(folder)
    df1 = pd.read_parquet(single)
    assert list(df.columns) == EPISODE_SCHEMA.names and len(df) == 8
    assert df["episode_id"].tolist() == df1["episode_id"].tolist()
    assert df["seed"].tolist() == df1["seed"].tolist()
    assert df["geodesic_distance"].tolist() == df1["geodesic_distance"].tolist()


def test_polars_reads_the_folder(both):
    _, folder, _ = both
    assert (
        pl.read_parquet(folder)["episode_id"].to_list()
        == pd.read_parquet(folder)["episode_id"].tolist()
    )


def test_duckdb_reads_the_folder(both):
    _, folder, _ = both
    assert duckdb.sql(f"select count(*) from read_parquet('{folder}/*.parquet')").fetchall() == [
        (8,)
    ]


def test_folder_sha256_is_over_the_file_digests_in_order(both):
    single, folder, _ = both
    files = episode_folder_files(folder)
    expected = hashlib.sha256("".join(file_sha256(f) for f in files).encode()).hexdigest()
    assert episodes_sha256(folder) == expected
    assert episodes_sha256(single) == file_sha256(single)


def test_evaluating_the_folder_gives_the_rows_of_the_file(both, tmp_path):
    single, folder, _ = both

    def run(path, out):
        return evaluate(
            EvaluationRequest(
                policy="random",
                policy_args={},
                episodes=path,
                modes=("ncns",),
                seed=1,
                max_episodes_per_scene=2,
            ),
            out,
            workers=1,
            progress=False,
        )

    a, b = run(single, tmp_path / "a.json"), run(folder, tmp_path / "b.json")
    assert a["episodes"] == b["episodes"] and a["modes"] == b["modes"]
    assert b["episodes_sha256"] == episodes_sha256(folder) != a["episodes_sha256"]
    assert b["episodes_file"] == str(folder)


def test_cli_generate_folder_and_evaluate_it(tmp_path):
    out = tmp_path / "set"
    r = CliRunner().invoke(
        main,
        [
            "generate",
            "--scene",
            "procedural:3",
            "--episodes-per-scene",
            "2",
            "--seed",
            "1",
            "--out",
            str(out),
            "--workers",
            "1",
            "--quiet",
        ],
    )
    assert r.exit_code == 0, r.output
    assert [p.name for p in out.iterdir()] == ["00000-procedural-3.parquet"]
    r = CliRunner().invoke(
        main,
        [
            "evaluate",
            "--policy",
            "random",
            "--episodes",
            str(out),
            "--mode",
            "ncns",
            "--workers",
            "1",
            "--out",
            str(tmp_path / "r.json"),
            "--quiet",
        ],
    )
    assert r.exit_code == 0 and "2 episodes" in r.output, r.output


# --- atomic writes --------------------------------------------------------------------------------


def parts_of(folder):
    files = episode_folder_files(folder)
    out = []
    for f in files:
        eps, meta = read_episodes(f)
        out.append((eps, meta))
    return out


def test_a_failed_write_leaves_no_folder_and_no_temp(both, tmp_path, monkeypatch):
    _, folder, _ = both
    parts = parts_of(folder)
    real = pq.write_table
    calls = []

    def second_fails(table, where, **kw):
        calls.append(where)
        if len(calls) == 2:
            raise OSError("disk full")
        real(table, where, **kw)

    monkeypatch.setattr(pq, "write_table", second_fails)
    from sos_bench.errors import OutputError

    with pytest.raises(OutputError, match=r"new: cannot write it \(disk full"):
        write_episode_folder(tmp_path / "new", parts)
    assert list(tmp_path.iterdir()) == []


def test_a_failed_rewrite_keeps_the_old_folder(both, tmp_path, monkeypatch):
    _, folder, _ = both
    target = tmp_path / "set"
    shutil.copytree(folder, target)
    before = {p.name: p.read_bytes() for p in target.iterdir()}
    parts = parts_of(folder)
    monkeypatch.setattr(pq, "write_table", lambda *a, **k: (_ for _ in ()).throw(OSError("x")))
    with pytest.raises(SosBenchError, match="cannot write it"):  # an OutputError, one line
        write_episode_folder(target, parts[:1])
    assert {p.name: p.read_bytes() for p in target.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set"]


def test_parts_may_stream_and_a_wrong_count_writes_nothing(both, tmp_path):
    _, folder, _ = both
    parts = parts_of(folder)
    write_episode_folder(tmp_path / "streamed", iter(parts), count=2)
    assert read_episodes(tmp_path / "streamed") == read_episodes(folder)
    with pytest.raises(ValueError, match="count=3"):
        write_episode_folder(tmp_path / "short", iter(parts), count=3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["streamed"]


def test_rewriting_replaces_the_whole_folder(both, tmp_path):
    _, folder, _ = both
    target = tmp_path / "set"
    shutil.copytree(folder, target)
    write_episode_folder(target, parts_of(folder)[:1])
    assert [p.name for p in target.iterdir()] == ["00000-procedural-3.parquet"]
    assert len(read_episodes(target)[0]) == 4


def test_a_folder_with_other_things_is_not_replaced(both, tmp_path):
    _, folder, _ = both
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(SosBenchError, match="holds other things"):
        write_episode_folder(tmp_path / "mine", parts_of(folder))
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"


# --- refusals on read -----------------------------------------------------------------------------


def test_an_incomplete_folder_is_refused(both, tmp_path):
    _, folder, _ = both
    target = tmp_path / "set"
    shutil.copytree(folder, target)
    episode_folder_files(target)[0].unlink()
    with pytest.raises(SchemaError, match=r"incomplete.*1 file\(s\) for 2 part\(s\).*\[0\]"):
        read_episodes(target)


def test_a_folder_mixing_runs_is_refused(both, tmp_path):
    single, folder, _ = both
    target = tmp_path / "set"
    shutil.copytree(folder, target)
    other = scene_jobs(["procedural:5"], 2, seed=1, split="custom", params=SamplingParameters())
    generate_episode_set(other, tmp_path / "other", workers=1, progress=False)
    shutil.copy(episode_folder_files(tmp_path / "other")[0], target / "00002-procedural-5.parquet")
    with pytest.raises(SchemaError, match="incomplete or mixed"):
        read_episodes(target)
    (target / "00002-procedural-5.parquet").unlink()
    shutil.copy(single, target / "99999-single.parquet")
    with pytest.raises(SchemaError, match="not a part of the same"):
        read_episodes(target)


def test_an_empty_folder_is_refused(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(SchemaError, match="no episode files"):
        read_episodes(tmp_path / "empty")


def test_a_folder_of_plain_episode_files_reads_in_name_order(both, tmp_path):
    single, _, _ = both
    eps, meta = read_episodes(single)
    from sos_bench.episodes import write_episodes

    (tmp_path / "plain").mkdir()
    write_episodes(tmp_path / "plain" / "a.parquet", eps[:4], meta)
    write_episodes(tmp_path / "plain" / "b.parquet", eps[4:], meta)
    back, meta2 = read_episodes(tmp_path / "plain")
    assert back == eps and meta2.scenes == meta.scenes
    write_episodes(tmp_path / "plain" / "c.parquet", eps[:1], meta)
    with pytest.raises(SchemaError, match="duplicate episode_id"):
        read_episodes(tmp_path / "plain")
