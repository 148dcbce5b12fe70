"""Tour episodes (schema v3): the record, its Parquet columns and its checks."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from sos_bench.datasets import load_recipe
from sos_bench.episodes.generate import generate_episode_set, scene_jobs
from sos_bench.episodes.io import read_episodes, read_episodes_table, write_episodes
from sos_bench.episodes.schema import METADATA_KEY, Episode, EpisodeSetMetadata
from sos_bench.episodes.tour_sampling import TourSamplingParameters
from sos_bench.episodes.tour_schema import (
    MAX_TOUR_TARGETS,
    SCHEMA_DOC,
    TOUR_EPISODE_SCHEMA,
    TOUR_SCHEMA_VERSION,
    TourEpisode,
)
from sos_bench.errors import SchemaError
from sos_bench.spec import DEFAULT_SPEC
from sos_bench.tours import (
    greedy_tour,
    nearest_first_order,
    nearest_first_tour,
    shortest_tour_with_subsets,
)

ROOT = Path(__file__).resolve().parents[1]
_L = 2.0 + math.hypot(2.0, 3.0)
_PATH = [[0.0, 0.0], [2.0, 0.0], [0.0, 3.0]]


def tour_episode(**changes) -> TourEpisode:
    """A consistent hand-made two-target episode: S at the origin, goals (2, 0) then (0, 3)."""
    fields = dict(
        episode_id="e0",
        scene_id="scene",
        split="test",
        start_position=[0.0, 0.0, 0.0],
        start_yaw=0.5,
        target_positions=[[3.0, 0.0, 1.0], [0.0, 4.0, 1.2]],
        target_kinds=("point", "surface"),
        target_normals=[[0.0, 0.0, 0.0], [0.0, -1.0, 0.0]],
        euclidean_distances=[3.0, 4.0],
        visible_cell_counts=(5, 6),
        tour_path=_PATH,
        tour_length=_L,
        tour_order=(0, 1),
        tour_goals=[[2.0, 0.0], [0.0, 3.0]],
        first_seen_lengths=[2.0, _L],
        subset_tour_lengths=[2.0, 3.0, _L],
        nearest_first_order=(0, 1),
        nearest_first_path=_PATH,
        nearest_first_length=_L,
        greedy_order=(0, 1),
        greedy_path=_PATH,
        greedy_length=_L,
        max_steps=60,
        seed=7,
    )
    fields.update(changes)
    return TourEpisode(**fields)


def test_the_record_holds_read_only_float64_arrays_and_tuples():
    episode = tour_episode()
    assert episode.target_count == 2
    assert TOUR_SCHEMA_VERSION == "3" and MAX_TOUR_TARGETS == 5
    for name in ("start_position", "target_positions", "tour_path", "subset_tour_lengths"):
        array = getattr(episode, name)
        assert array.dtype == np.float64 and not array.flags.writeable
    assert episode.tour_order == (0, 1) and isinstance(episode.visible_cell_counts, tuple)
    normals = episode.target_surface_normals
    assert normals[0] is None and np.array_equal(normals[1], [0.0, -1.0, 0.0])
    with pytest.raises(dataclasses.FrozenInstanceError):
        episode.tour_length = 1.0  # type: ignore[misc]


def test_a_row_and_an_arrow_table_give_the_record_back():
    episode = tour_episode()
    row = episode.to_row()
    assert list(row) == TOUR_EPISODE_SCHEMA.names
    table = pa.Table.from_pylist([row], schema=TOUR_EPISODE_SCHEMA)
    assert TourEpisode.from_row(table.to_pylist()[0]) == episode
    assert TourEpisode.from_row(table.to_pandas().iloc[0].to_dict()) == episode
    assert tour_episode(seed=8) != episode


def test_the_schema_doc_describes_exactly_the_columns():
    assert list(SCHEMA_DOC) == TOUR_EPISODE_SCHEMA.names
    assert [f.name for f in dataclasses.fields(TourEpisode)] == TOUR_EPISODE_SCHEMA.names


_SIX = [[float(k), 1.0, 1.0] for k in range(1, 7)]


@pytest.mark.parametrize(
    ("changes", "field", "words"),
    [
        ({"target_positions": _SIX}, "target_positions", "1 to 5"),
        ({"target_positions": [[3.0, 0.0]]}, "target_positions", "shape"),
        ({"target_kinds": ("point",)}, "target_kinds", "1 entries for 2"),
        ({"target_kinds": ("point", "label")}, "target_kinds[1]", "must be one of"),
        ({"target_normals": [[0, 0, 0], [0, 0, 0]]}, "target_normals[1]", "unit"),
        ({"euclidean_distances": [3.0, 4.5]}, "euclidean_distances[1]", "apart on the floor"),
        ({"euclidean_distances": [3.0]}, "euclidean_distances", "shape"),
        ({"visible_cell_counts": (5, 0)}, "visible_cell_counts[1]", "empty"),
        ({"tour_order": (0, 0)}, "tour_order", "permutation"),
        ({"greedy_order": (1, 2)}, "greedy_order", "permutation"),
        ({"nearest_first_order": (0,)}, "nearest_first_order", "1 entries"),
        ({"tour_path": [[0.5, 0.0], [2.0, 0.0], [0.0, 3.0]]}, "tour_path", "begin at"),
        ({"tour_length": _L + 0.1}, "tour_length", "m long"),
        ({"greedy_path": [[0.0, 0.0], [0.0, 3.0]]}, "greedy_length", "m long"),
        ({"subset_tour_lengths": [2.0, _L]}, "subset_tour_lengths", "2^K - 1 = 3"),
        ({"subset_tour_lengths": [2.0, -3.0, _L]}, "subset_tour_lengths[1]", "negative"),
        ({"subset_tour_lengths": [2.0, 3.0, 4.0]}, "subset_tour_lengths", "tour_length"),
        ({"first_seen_lengths": [2.0, _L + 1]}, "first_seen_lengths[1]", "beyond"),
        ({"tour_goals": [[2.0, 0.0]] * 3}, "tour_goals", "3 goals"),
        ({"tour_goals": [[2.0, 0.0], [0.0, 2.0]]}, "tour_path", "end at"),
        ({"max_steps": 0}, "max_steps", ">= 1"),
        ({"seed": 1.5}, "seed", "integer"),
        ({"episode_id": ""}, "episode_id", "non-empty"),
    ],
)
def test_a_record_that_does_not_match_its_targets_is_refused_naming_the_field(
    changes, field, words
):
    with pytest.raises(ValueError, match=r"^[^\n]*$") as caught:
        tour_episode(**changes)
    message = str(caught.value)
    assert f"TourEpisode.{field}" in message and words in message, message


# --- files ----------------------------------------------------------------------------------


def _metadata() -> EpisodeSetMetadata:
    return EpisodeSetMetadata(
        spec=DEFAULT_SPEC, scenes={"scene": {"source": "analytic:test", "sha256": "0" * 64}}
    )


def test_a_v3_file_round_trips_and_v1_files_still_read_as_episodes(tmp_path):
    episodes = [tour_episode(), tour_episode(episode_id="e1", seed=8)]
    path = tmp_path / "tours.parquet"
    write_episodes(path, episodes, _metadata())
    back, meta = read_episodes(path)
    assert meta.schema_version == TOUR_SCHEMA_VERSION
    assert all(isinstance(e, TourEpisode) for e in back) and back == episodes
    table, _ = read_episodes_table(path)
    assert table.schema.names == TOUR_EPISODE_SCHEMA.names
    again = tmp_path / "again.parquet"
    write_episodes(again, back, meta)
    assert again.read_bytes() == path.read_bytes()
    # a v1 file of the committed splits: Episode records, unchanged
    v1, v1_meta = read_episodes(ROOT / "datasets" / "sos-procedural-v1" / "test.parquet")
    assert v1_meta.schema_version == "1" and all(type(e) is Episode for e in v1)


def test_tour_and_single_target_episodes_do_not_share_a_file(tmp_path):
    v1, _ = read_episodes(ROOT / "datasets" / "sos-procedural-v1" / "test.parquet")
    with pytest.raises(ValueError, match="cannot share one file"):
        write_episodes(tmp_path / "x.parquet", [tour_episode(), v1[0]], _metadata())
    assert not (tmp_path / "x.parquet").exists()


def _write_rows(path, rows) -> None:
    """A v3 file with these rows as they are (no record checks), as an edited file would be."""
    meta = dataclasses.replace(_metadata(), schema_version=TOUR_SCHEMA_VERSION)
    schema = TOUR_EPISODE_SCHEMA.with_metadata({METADATA_KEY: meta.to_json()})
    pq.write_table(pa.Table.from_pylist(rows, schema=schema), path)


@pytest.mark.parametrize(
    ("column", "value", "words"),
    [
        ("target_positions", _SIX, "TourEpisode.target_positions holds 6 targets"),
        ("visible_cell_counts", [5, 0], "TourEpisode.visible_cell_counts[1] is 0"),
        ("tour_order", [1, 1], "TourEpisode.tour_order must be a permutation"),
        ("tour_path", [[0.5, 0.0], [2.0, 0.0], [0.0, 3.0]], "tour_path does not begin at"),
        ("subset_tour_lengths", [2.0, _L], "TourEpisode.subset_tour_lengths has shape (2,)"),
        ("greedy_length", -1.0, "TourEpisode.greedy_length is -1.0"),
        ("target_kinds", ["point"], "TourEpisode.target_kinds has 1 entries for 2"),
        ("tour_length", float("nan"), "column 'tour_length' holds the non-finite value"),
    ],
)
def test_a_bad_v3_file_is_refused_on_read_in_one_line_naming_episode_and_field(
    tmp_path, column, value, words
):
    rows = [tour_episode().to_row(), tour_episode(episode_id="e1").to_row()]
    rows[1][column] = value
    path = tmp_path / "bad.parquet"
    _write_rows(path, rows)
    for read in (read_episodes, read_episodes_table):
        with pytest.raises(SchemaError) as caught:
            read(path)
        message = str(caught.value)
        assert "\n" not in message and "episode_id 'e1'" in message, message
        assert words in message, message


# --- sampling and generation -----------------------------------------------------------------

TOUR_SCENES = ["procedural:3", "procedural:11"]


@pytest.fixture(scope="module")
def tour_set(tmp_path_factory):
    """Tour episodes of two small scenes by the command line (K cycled 2, 3)."""
    from click.testing import CliRunner

    from sos_bench.cli import main

    out = tmp_path_factory.mktemp("tours") / "tours.parquet"
    args = ["generate", *(a for s in TOUR_SCENES for a in ("--scene", s)), "--targets", "2,3"]
    args += ["--episodes-per-scene", "3", "--seed", "5", "--out", str(out), "--quiet"]
    result = CliRunner().invoke(main, [*args, "--workers", "2"])
    assert result.exit_code == 0, result.output
    return out


def test_every_tour_episode_obeys_the_sampling_rules(tour_set):
    from sos_bench.geodesics import polyline_length, shortest_path_to_set
    from sos_bench.grid import compute_grid
    from sos_bench.raycast import RayCaster
    from sos_bench.scenes import load_scene
    from sos_bench.sim import S_MAX
    from sos_bench.visibility import candidate_set, observable

    episodes, meta = read_episodes(tour_set)
    assert meta.schema_version == "3" and len(episodes) == 6
    assert meta.generator["sampling"]["targets"] == [2, 3]
    p = TourSamplingParameters(targets=(2, 3))
    for scene_id, entry in meta.scenes.items():
        scene = load_scene(entry["source"])
        grid, caster = compute_grid(scene, meta.spec), RayCaster.from_scene(scene)
        mine = [e for e in episodes if e.scene_id == scene_id]
        assert [e.target_count for e in mine] == [2, 3, 2]  # cycled by the episode's index
        for e in mine:
            s, k = e.start_position, e.target_count
            floor = e.target_positions[:, :2]
            assert (p.min_distance <= e.euclidean_distances).all()
            assert (e.euclidean_distances <= p.max_distance).all()
            gaps = np.hypot(*(floor[:, None] - floor[None]).transpose(2, 0, 1))
            assert (gaps[~np.eye(k, dtype=bool)] >= p.min_separation).all()
            band = e.target_positions[:, 2] - grid.floor_height
            assert ((band >= 0.5) & (band <= 1.5)).all() and e.target_kinds == ("point",) * k
            assert k * 1.0 <= e.tour_length <= k * 4.0
            assert e.max_steps == math.ceil(2 * e.tour_length / S_MAX) + 20 * k
            yaws = np.radians(np.arange(360))
            poses = np.column_stack([np.full(360, s[0]), np.full(360, s[1]), yaws])
            sets = []
            for t, target in enumerate(e.target_positions):
                assert not observable(caster, poses, target, grid.floor_height, meta.spec).any()
                sets.append(candidate_set(grid, caster, target, meta.spec))
                assert e.visible_cell_counts[t] == sets[-1].sum()
            # the stored ground truth is the tours module's, from these sets: the programme's
            # tour, or the nearest-first or greedy tour where shorter
            programme, subsets = shortest_tour_with_subsets(grid, s[:2], sets)
            naive = nearest_first_tour(grid, s[:2], sets, e.target_positions)
            greedy = greedy_tour(grid, s[:2], sets)
            tour = min((programme, naive, greedy), key=lambda t: t.length)
            assert e.tour_path.tobytes() == tour.points.tobytes() and e.tour_order == tour.order
            assert e.subset_tour_lengths.tolist() == [*subsets[:-1], tour.length]
            assert e.first_seen_lengths.tolist() == list(tour.first_seen)
            assert e.tour_length <= programme.length
            for t in range(k):
                alone = shortest_path_to_set(grid, s[:2], sets[t])
                assert e.subset_tour_lengths[(1 << t) - 1] == alone.length
            assert e.greedy_path.tobytes() == greedy.points.tobytes()
            assert e.nearest_first_path.tobytes() == naive.points.tobytes()
            assert e.greedy_length >= e.tour_length
            assert e.nearest_first_order == nearest_first_order(s, e.target_positions)
            assert e.nearest_first_length >= e.tour_length
            assert polyline_length(e.nearest_first_path) == pytest.approx(e.nearest_first_length)


def test_the_same_seed_gives_the_same_bytes_whatever_the_worker_count(tour_set, tmp_path):
    params = TourSamplingParameters(targets=(2, 3))
    jobs = scene_jobs(TOUR_SCENES, 3, seed=5, split="custom", params=params)
    out = tmp_path / "again.parquet"
    generate_episode_set(
        jobs, out, workers=1, progress=False, generator_info={"split": "custom", "seed": 5}
    )
    assert out.read_bytes() == tour_set.read_bytes()


def test_the_tour_recipe_is_scene_disjoint_over_v2_scenes_and_the_real_buildings():
    tours, v2, real = (load_recipe(n) for n in ("sos-tour-v1", "sos-procedural-v2", "sos-real-v1"))
    splits = {name: tours.split(name) for name in ("train", "val", "test")}
    scenes = {name: set(split.sources) for name, split in splits.items()}
    assert not (scenes["train"] & scenes["val"]) and not (scenes["test"] & scenes["train"])
    assert scenes["test"] == set(real.split("test").sources) and len(scenes["test"]) == 9
    v2_test = set(v2.split("test").sources)
    assert all(s.startswith("procedural-v2:") for s in scenes["train"] | scenes["val"])
    assert not ((scenes["train"] | scenes["val"]) & v2_test)
    for split in splits.values():
        assert split.targets == (2, 3, 4, 5) and split.episodes_per_scene % 4 == 0


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--targets", "6"], ["--targets", "from 1 to 5"]),
        (["--targets", "2,x"], ["--targets", "2,3,4,5"]),
        (["--targets", "2", "--min-ratio", "1.2"], ["--min-ratio", "tour episodes"]),
        (["--min-separation", "1"], ["--min-separation needs --targets"]),
    ],
)
def test_bad_tour_options_are_usage_errors(tmp_path, no_work, args, words):
    from click.testing import CliRunner

    from sos_bench.cli import main

    out = tmp_path / "x.parquet"
    result = CliRunner().invoke(
        main, ["generate", "--scene", "procedural:3", "--out", str(out), *args]
    )
    assert result.exit_code == 2 and "Traceback" not in result.output, result.output
    (line,) = [line for line in result.output.splitlines() if line.startswith("Error: ")]
    assert all(word in line for word in words), line
    assert not out.exists()


def test_the_spec_table_of_v3_columns_is_the_schema_doc_with_the_files_types(tmp_path):
    """docs/spec.md section 18 lists every v3 column, in file order, with the type a reader of a
    v3 file sees and SCHEMA_DOC's text (regenerate the table from SCHEMA_DOC when it changes)."""
    import re

    text = (ROOT / "docs" / "spec.md").read_text()
    section = text[text.index("## 18. Tour episodes") :]
    rows = re.findall(r"^\| `(\w+)` \| `([^`]+)` \| (.*) \|$", section, flags=re.M)
    path = tmp_path / "one.parquet"
    write_episodes(path, [tour_episode()], _metadata())
    schema = pq.read_schema(path)
    assert rows == [(f.name, str(f.type), SCHEMA_DOC[f.name]) for f in schema]


def test_stats_summarises_a_tour_set_per_k(tmp_path):
    import json

    from click.testing import CliRunner

    from sos_bench.cli import main

    path = tmp_path / "tours.parquet"
    write_episodes(path, [tour_episode(), tour_episode(episode_id="e1")], _metadata())
    result = CliRunner().invoke(main, ["stats", str(path), "--json"])
    assert result.exit_code == 0, result.output
    stats = json.loads(result.output)
    assert stats["episodes"] == 2 and stats["by_target_count"]["2"]["mean_tour_length"] == _L
    assert stats["mean_greedy_to_tour"] == 1.0 and stats["mean_max_steps"] == 60
    text = CliRunner().invoke(main, ["stats", str(path)])
    assert text.exit_code == 0 and "tour episodes 2 in 1 scene(s)" in text.output
    refused = CliRunner().invoke(main, ["stats", str(path), "--plot", str(tmp_path / "p.png")])
    assert refused.exit_code == 2 and "single-target" in refused.output


def test_one_building_of_the_committed_test_split_regenerates_row_for_row():
    """The committed sos-tour-v1 test split (its sha256 pinned in the recipe) holds, for its
    smallest building, exactly the rows and rejections that generating that building's scene
    job gives now (the whole split takes minutes: docs/performance.md, Tour generation)."""
    from sos_bench.episodes.generate import scene_part_bytes
    from sos_bench.episodes.io import read_episodes_metadata

    split = load_recipe("sos-tour-v1").split("test")
    committed = split.committed_file()
    params = TourSamplingParameters(targets=split.targets)
    jobs = scene_jobs(
        list(split.scenes),
        split.episodes_per_scene,
        split.seed,
        "test",
        params,
        sources=list(split.sources),
    )
    job = jobs[split.sources.index("aws_small_house_3d/small_house_collision.glb")]
    part = pq.read_table(pa.BufferReader(scene_part_bytes(job)))
    rows = part.to_pylist()
    assert len(rows) == split.episodes_per_scene
    scene_id = rows[0]["scene_id"]
    stored = [r for r in pq.read_table(committed).to_pylist() if r["scene_id"] == scene_id]
    assert rows == stored
    meta = read_episodes_metadata(committed)
    part_meta = EpisodeSetMetadata.from_json(part.schema.metadata[METADATA_KEY.encode()])
    assert part_meta.generator["rejections"] == meta.generator["rejections"][scene_id]
    assert part_meta.scenes[scene_id] == meta.scenes[scene_id]


def test_surface_tours_put_every_target_on_a_face_seen_from_in_front(tmp_path):
    from sos_bench.grid import compute_grid
    from sos_bench.raycast import RayCaster
    from sos_bench.scenes import load_scene
    from sos_bench.visibility import candidate_set

    scene = load_scene("procedural:3")
    grid = compute_grid(scene, DEFAULT_SPEC)
    params = TourSamplingParameters(targets=(2, 3), target_kind="surface")
    jobs = scene_jobs(["procedural:3"], 2, seed=4, split="custom", params=params)
    generate_episode_set(jobs, tmp_path / "s.parquet", workers=1, progress=False)
    episodes, meta = read_episodes(tmp_path / "s.parquet")
    assert meta.generator["sampling"]["surface"]["reading_range"] == 3.0
    caster = RayCaster.from_scene(scene)
    for e in episodes:
        assert e.target_kinds == ("surface",) * e.target_count
        s_cell = tuple(int(v[0]) for v in grid.world_to_cell(e.start_position[None, :2]))
        for t, normal in enumerate(e.target_surface_normals):
            assert normal is not None and abs(np.linalg.norm(normal) - 1) < 1e-9
            g = candidate_set(grid, caster, e.target_positions[t], meta.spec, None, normal)
            assert g.sum() == e.visible_cell_counts[t] and not g[s_cell]
