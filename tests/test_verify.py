"""`sos-bench verify`: the committed results' rows and the committed splits' ground truth come
out of this code again, and an edited row or episode is found, named by episode and field."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from sos_bench.cli import main
from sos_bench.results import recomputed_results
from sos_bench.verify import (
    first_mismatch,
    sample_indices,
    verify_episode_file,
    verify_results_file,
)

ROOT = Path(__file__).resolve().parents[1]
LEADERBOARDS = (
    "sos-procedural-v1",
    "sos-procedural-v2",
    "sos-real-v1",
    "sos-surface-v1",
    "sos-tour-v1",
)
ONE_EPISODE = 1e-9  # --sample: ceil(F * N) = 1 episode, all its modes
RESULTS_SAMPLE_SEED = {
    "sos-procedural-v1": 284,  # procedural-3003:0012
    "sos-procedural-v2": 16,  # procedural-v2-3007:0016
    "sos-real-v1": 169,  # depot:0004
    "sos-surface-v1": 315,  # small_house_collision:0006
    "sos-tour-v1": 2026,  # levinelobby:0005 (K = 3: tests/test_tour_memory.py's episode)
}
"""The seeded episode each table's six files re-run: one whose rows end in all three outcomes
(a success, a collision and a timeout among the six policies and three modes), in a small
scene, and of the fewest steps of those (seed 2026 drew csail:0005 for sos-surface-v1: 1,168
steps in a large building, 22 s). The tour table keeps the episode on which the old
Odometry failed."""
SPLIT_SAMPLE = {"sos-tour-v1": (0.025, 2)}
"""--sample and the episodes it gives where not 1 % (>= 3): the 72 tours, 2 (K = 2, 2 s each)."""
TOUR_SPLIT = ROOT / "datasets" / "sos-tour-v1" / "test.parquet"


@pytest.mark.parametrize("dataset", LEADERBOARDS)
def test_every_committed_results_file_reproduces_a_sample_of_its_rows(dataset):
    files = sorted((ROOT / "leaderboards" / f"{dataset}-test").glob("*.json"))
    assert len(files) == 6
    outcomes = set()
    contexts: dict = {}  # the same seeded episode in each file of a table: its scene loaded once
    for path in files:
        seed = RESULTS_SAMPLE_SEED[dataset]
        outcome = verify_results_file(path, sample=ONE_EPISODE, sample_seed=seed, contexts=contexts)
        assert outcome.mismatch is None, outcome.summary()
        assert outcome.checked == len(json.loads(path.read_text())["modes"])  # 1 episode x modes
        rows = json.loads(path.read_text())["episodes"]
        ids = list(dict.fromkeys(r["episode_id"] for r in rows))
        (k,) = sample_indices(len(ids), ONE_EPISODE, seed)
        outcomes.update(r["outcome"] for r in rows if r["episode_id"] == ids[k])
    assert len(contexts) == 1  # one scene, loaded for the first file, shared by the others
    if dataset != "sos-tour-v1":  # the rows re-run end in every outcome
        assert outcomes == {"success", "collision", "timeout"}, outcomes


@pytest.mark.parametrize("dataset", LEADERBOARDS)
def test_every_committed_split_reproduces_the_ground_truth_of_a_sample(dataset):
    sample, least = SPLIT_SAMPLE.get(dataset, (0.01, 3))
    outcome = verify_episode_file(
        ROOT / "datasets" / dataset / "test.parquet", sample=sample, sample_seed=2026
    )
    assert outcome.mismatch is None, outcome.summary()
    assert outcome.checked >= least


def test_the_committed_tour_split_verifies_on_the_cli():
    """Seed 2026 draws levinelobby:0005 (K = 3, 7 subset tours): every tour field recomputed."""
    args = ["verify", str(TOUR_SPLIT), "--sample", str(ONE_EPISODE), "--sample-seed", "2026"]
    result = CliRunner().invoke(main, [*args, "--quiet"])
    assert result.exit_code == 0, result.output
    assert result.output.endswith("1 of 72 episodes recomputed, all identical\n"), result.output


@pytest.mark.parametrize(
    ("field", "edit"),
    [
        ("visible_cell_counts", lambda row: row["visible_cell_counts"].__setitem__(1, 1)),
        # a subset's length: the reader checks only the last (the whole tour's)
        ("subset_tour_lengths", lambda row: row["subset_tour_lengths"].__setitem__(0, 9.75)),
        # greedy_path with its length: the reader checks that they agree and that it starts at S
        ("greedy_path", lambda row: _move_last_point(row, "greedy_path", "greedy_length")),
    ],
)
def test_an_edited_tour_field_is_found_in_one_line_naming_episode_and_field(tmp_path, field, edit):
    """Two K = 2 tours of the smallest building, the second edited where the reader cannot
    see it (it refuses inconsistent records on read): exit 1, one line, no traceback."""
    table = pq.read_table(TOUR_SPLIT)
    rows = [
        r
        for r in table.to_pylist()
        if r["episode_id"] in ("small_house_collision:0000", "small_house_collision:0004")
    ]
    assert [len(r["target_positions"]) for r in rows] == [2, 2]
    edit(rows[1])
    edited = tmp_path / "tours.parquet"
    pq.write_table(pa.Table.from_pylist(rows, schema=table.schema), edited)
    result = CliRunner().invoke(main, ["verify", str(edited), "--quiet"])
    assert result.exit_code == 1, result.output
    assert isinstance(result.exception, SystemExit), result.exc_info  # no traceback
    (line,) = result.output.splitlines()
    assert line.startswith(
        f"mismatch: {edited}: episode 'small_house_collision:0004': {field} is "
    ), line


def _move_last_point(row: dict, path: str, length: str) -> None:
    """Move the polyline's last point 0.1 m along x, its stored length made to agree."""
    import numpy as np

    points = np.asarray(row[path], dtype=np.float64)
    points[-1, 0] += 0.1
    row[path] = points.tolist()
    row[length] = float(np.hypot(*np.diff(points, axis=0).T).sum())


def test_a_consistently_edited_row_is_found_naming_episode_mode_and_field(tmp_path):
    """A row edited with the totals rebuilt to match passes leaderboard --check; verify finds it."""
    source = ROOT / "leaderboards" / "sos-procedural-v1-test" / "oracle-inspection.json"
    data = json.loads(source.read_text())
    ids = list(dict.fromkeys(r["episode_id"] for r in data["episodes"]))
    (k,) = sample_indices(len(ids), ONE_EPISODE, 7)
    row = next(r for r in data["episodes"] if r["episode_id"] == ids[k] and r["mode"] == "cns")
    row["path_length"] += 0.25
    row["spl"] = row["spl"] * 0.9
    data.update(recomputed_results(data, "edited"))
    edited = tmp_path / "oracle-inspection.json"
    edited.write_text(json.dumps(data, indent=1))
    check = CliRunner().invoke(main, ["leaderboard", str(edited)])
    assert check.exit_code == 0, check.output  # the totals hold together
    result = CliRunner().invoke(
        main, ["verify", str(edited), "--sample", str(ONE_EPISODE), "--sample-seed", "7", "--quiet"]
    )
    assert result.exit_code == 1, result.output
    (line,) = [x for x in result.output.splitlines() if x.startswith("mismatch:")]
    assert f"episode {ids[k]!r} mode cns: spl is" in line, line


def test_the_unedited_file_verifies_on_the_cli(tmp_path):
    source = ROOT / "leaderboards" / "sos-procedural-v1-test" / "oracle-inspection.json"
    result = CliRunner().invoke(
        main, ["verify", str(source), "--sample", str(ONE_EPISODE), "--sample-seed", "7", "--quiet"]
    )
    assert result.exit_code == 0, result.output
    assert "3 of 1260 rows recomputed, all identical" in result.output


def test_a_target_moved_with_its_cheap_fields_fixed_is_found(tmp_path):
    """The read checks catch a target moved alone; one moved with its Euclidean distance and
    ratio made consistent passes them, and verify finds the stale ground truth."""
    import numpy as np

    split = ROOT / "datasets" / "sos-procedural-v1" / "test.parquet"
    table = pq.read_table(split)
    rows = table.to_pylist()[:6]  # a few episodes: verify recomputes each
    row = rows[5]
    start = np.asarray(row["start_position"][:2])
    target = np.asarray(row["target_position"])
    target[:2] = start + (target[:2] - start) * 1.05  # 5 % further along the same line
    row["target_position"] = target.tolist()
    row["euclidean_distance"] = float(np.hypot(*(target[:2] - start)))
    row["geodesic_ratio"] = row["geodesic_distance"] / row["euclidean_distance"]
    edited = tmp_path / "moved.parquet"
    pq.write_table(pa.Table.from_pylist(rows, schema=table.schema), edited)
    outcome = verify_episode_file(edited, sample=1.0)  # reads fine, then recomputes all
    assert outcome.mismatch is not None
    assert outcome.mismatch.episode_id == row["episode_id"], outcome.summary()


def test_verify_of_results_needs_its_episode_set(tmp_path):
    source = ROOT / "leaderboards" / "sos-procedural-v1-test" / "random.json"
    data = json.loads(source.read_text())
    data["dataset"] = None
    data["episodes_file"] = "elsewhere/test.parquet"
    moved = tmp_path / "random.json"
    moved.write_text(json.dumps(data))
    result = CliRunner().invoke(main, ["verify", str(moved), "--quiet"])
    assert result.exit_code == 2 and "pass it with --episodes FILE" in result.output
    other = tmp_path / "other.parquet"
    shutil.copy(ROOT / "datasets" / "sos-procedural-v2" / "test.parquet", other)
    result = CliRunner().invoke(main, ["verify", str(moved), "--episodes", str(other), "--quiet"])
    assert result.exit_code == 2 and "is not the episode set" in result.output


def test_first_mismatch_compares_exactly_as_json_stores():
    recorded = [{"episode_id": "a", "mode": "cs", "spl": 0.5, "steps": 3}]
    same = {("a", "cs"): {"spl": 0.5, "steps": 3}}
    assert first_mismatch(recorded, same, fields=["spl", "steps"], with_mode=True) is None
    off = {("a", "cs"): {"spl": 0.5000000000000001, "steps": 3}}
    found = first_mismatch(recorded, off, fields=["spl", "steps"], with_mode=True)
    assert (found.episode_id, found.mode, found.field) == ("a", "cs", "spl")
    missing = first_mismatch(recorded, {}, fields=["spl"], with_mode=True)
    assert missing.field == "(row)"


def test_sample_indices_are_seeded_sorted_and_sized():
    assert sample_indices(10, 1.0, 0) == list(range(10))
    a = sample_indices(1000, 0.01, 3)
    assert a == sample_indices(1000, 0.01, 3) and a == sorted(a) and len(a) == 10
    assert a != sample_indices(1000, 0.01, 4)
    assert len(sample_indices(420, ONE_EPISODE, 0)) == 1
