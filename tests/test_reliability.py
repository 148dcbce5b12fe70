"""Fault injection: each case of the reliability issue (hostile or unlucky use) as a test.

docs/reliability.md lists what the tool guarantees and names the test here (or elsewhere) that
shows each guarantee.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from sos_bench.cli import main
from sos_bench.errors import SosBenchError

ROOT = Path(__file__).resolve().parents[1]
COMMITTED_RESULTS = ROOT / "leaderboards" / "sos-procedural-v1-test"
COMMITTED_TABLE = ROOT / "leaderboards" / "sos-procedural-v1-test.md"


def _one_line_error(result, *needles):
    """The CLI failed with exit status 2 and one 'error: ...' line naming every needle."""
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def _copy_results(tmp_path, names=("random", "obstacle-avoider")):
    paths = []
    for name in names:
        p = tmp_path / f"{name}.json"
        p.write_bytes((COMMITTED_RESULTS / f"{name}.json").read_bytes())
        paths.append(p)
    return paths


def _edit(path, change):
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data, indent=1))


# ------------------------------------------------------------------------------------------
# 2. the leaderboard recomputes what it prints and refuses tampered or mixed results


def test_committed_table_is_recomputed_from_rows_byte_identical(tmp_path):
    paths = sorted(COMMITTED_RESULTS.glob("*.json"))
    out = tmp_path / "table.md"
    result = CliRunner().invoke(main, ["leaderboard", *map(str, paths), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.read_bytes() == COMMITTED_TABLE.read_bytes()


def test_edited_aggregate_fails_check_naming_the_field(tmp_path):
    paths = _copy_results(tmp_path)
    table = tmp_path / "table.md"
    CliRunner().invoke(main, ["leaderboard", *map(str, paths), "--out", str(table)])
    _edit(paths[0], lambda d: d["modes"]["ncns"]["sr"].update(mean=0.99))
    result = CliRunner().invoke(main, ["leaderboard", *map(str, paths), "--out", str(table),
                                       "--check"])
    _one_line_error(result, "random.json", "modes.ncns.sr.mean", "0.99")
    result = CliRunner().invoke(main, ["leaderboard", *map(str, paths)])  # rebuilding too
    _one_line_error(result, "modes.ncns.sr.mean")


def test_edited_row_fails_naming_the_episode_and_field(tmp_path):
    paths = _copy_results(tmp_path)

    def flip(d):
        row = d["episodes"][5]
        row["success"] = True  # outcome stays "timeout"

    _edit(paths[0], flip)
    eid = json.loads(paths[0].read_text())["episodes"][5]["episode_id"]
    result = CliRunner().invoke(main, ["leaderboard", *map(str, paths)])
    _one_line_error(result, eid, "success", "outcome")

    # a consistent edit of one row still changes the recomputed aggregates
    paths = _copy_results(tmp_path)

    def succeed(d):
        row = next(r for r in d["episodes"] if r["outcome"] == "timeout")
        row.update(success=True, outcome="success", spl=1.0)

    _edit(paths[0], succeed)
    result = CliRunner().invoke(main, ["leaderboard", *map(str, paths)])
    _one_line_error(result, "modes.", "per-episode rows give")


def test_rows_removed_are_refused(tmp_path):
    paths = _copy_results(tmp_path)
    _edit(paths[0], lambda d: d.update(episodes=[]))
    result = CliRunner().invoke(main, ["leaderboard", *map(str, paths)])
    _one_line_error(result, "no per-episode rows")


def test_different_max_steps_do_not_share_a_table(tmp_path):
    from sos_bench.leaderboard import leaderboard_of_files

    paths = _copy_results(tmp_path)
    _edit(paths[1], lambda d: d.update(max_steps=300))  # its rows (<= 100 steps) stay valid
    result = CliRunner().invoke(main, ["leaderboard", *map(str, paths)])
    _one_line_error(result, "max_steps", "--separate-tables")
    text = leaderboard_of_files(paths, separate_tables=True)
    assert text.count("## Settings") == 2 and "max_steps 300" in text
    assert "Random" in text and "Obstacle" in text


def test_different_spec_or_schema_do_not_share_a_table(tmp_path):
    for change, needle in ((lambda d: d["spec"].update(agent_radius=0.2), "spec"),
                           (lambda d: d.update(results_schema_version="2"),
                            "results_schema_version")):
        paths = _copy_results(tmp_path)
        _edit(paths[1], change)
        result = CliRunner().invoke(main, ["leaderboard", *map(str, paths)])
        _one_line_error(result, needle)
