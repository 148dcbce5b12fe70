"""The leaderboard table: a golden file, the bold/ordering rules and the refusals."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest
from results_copies import committed_results_copies

from sos_bench.errors import SosBenchError
from sos_bench.leaderboard import (
    ResultsError,
    check_leaderboard,
    leaderboard_markdown,
    load_results,
    per_scene_markdown,
    write_leaderboard,
)

GOLDEN = Path(__file__).parent / "golden" / "leaderboard.md"
SHA = "3f9a1c0b7d2e4f6a8b0c1d2e3f4a5b6c7d8e9f0a1b2c3d4e5f6a7b8c9d0e1f2a"


def _stat(mean, low, high):
    return {"mean": mean, "ci_low": low, "ci_high": high}


def _mode(sr, spl):
    return {
        "sr": _stat(*sr),
        "spl": _stat(*spl),
        "soft_spl": _stat(0.5, 0.45, 0.55),
        "collisions": _stat(1.0, 0.8, 1.2),
    }


def _result(pid, name, modes, *, privileged=False, sha=SHA, seed=0, evaluated=420):
    return {
        "sos_bench_version": "0.1.0",
        "git_hash": "abc123",
        "episodes_sha256": sha,
        "episodes_requested": 420,
        "episodes_evaluated": evaluated,
        "dataset": {"name": "sos-procedural-v1", "split": "test", "schema_version": "1"},
        "policy": {"id": pid, "args": {}, "name": name},
        "privileged": privileged,
        "seed": seed,
        "modes": modes,
        "episodes": [],
    }


def synthetic_results():
    """Four results: Ours best on most columns, DD-PPO best SR (C&S), Random ties Ours on
    SR (NC&NS) at the printed precision, Obstacle Avoider lacks C&NS, and an oracle that is
    better everywhere but privileged."""
    return [
        _result(
            "random",
            "Random",
            {
                "cs": _mode((0.2067, 0.1690, 0.2452), (0.0628, 0.0501, 0.0760)),
                "cns": _mode((0.1587, 0.1250, 0.1952), (0.0302, 0.0231, 0.0380)),
                "ncns": _mode((0.81488, 0.7740, 0.8524), (0.0264, 0.0190, 0.0345)),
            },
        ),
        _result(
            "ours",
            "Ours",
            {
                "cs": _mode((0.9207, 0.8952, 0.9452), (0.6657, 0.6402, 0.6911)),
                "cns": _mode((0.9038, 0.8762, 0.9310), (0.6536, 0.6270, 0.6799)),
                "ncns": _mode((0.8149, 0.7738, 0.8524), (0.6021, 0.5710, 0.6330)),
            },
        ),
        _result(
            "obstacle_avoider",
            "Obstacle Avoider",
            {
                "cs": _mode((0.137, 0.1071, 0.1690), (0.1017, 0.0790, 0.1250)),
                "ncns": _mode((0.137, 0.1071, 0.1690), (0.1017, 0.0790, 0.1250)),
            },
        ),
        _result(
            "ddppo",
            "DD-PPO",
            {
                "cs": _mode((0.9375, 0.9143, 0.9595), (0.6224, 0.5990, 0.6460)),
                "cns": _mode((0.7428, 0.7000, 0.7833), (0.3351, 0.3080, 0.3620)),
                "ncns": _mode((0.1961, 0.1595, 0.2357), (0.1233, 0.0990, 0.1480)),
            },
        ),
        _result(
            "oracle",
            "Shortest-path oracle",
            {
                "cs": _mode((1.0, 1.0, 1.0), (0.9812, 0.9760, 0.9860)),
                "cns": _mode((1.0, 1.0, 1.0), (0.9790, 0.9735, 0.9841)),
                "ncns": _mode((1.0, 1.0, 1.0), (0.9655, 0.9590, 0.9716)),
            },
            privileged=True,
        ),
    ]


def _write(tmp_path, results):
    paths = []
    for i, r in enumerate(results):
        p = tmp_path / f"r{i}.json"
        p.write_text(json.dumps(r))
        paths.append(p)
    return paths


def _rows(md):
    """{method: [cells]} of every table row in the markdown."""
    out = {}
    for line in md.splitlines():
        if line.startswith("| ") and not line.startswith("| Method"):
            cells = [c.strip() for c in line.strip("|").split(" | ")]
            out[cells[0]] = cells[1:]
    return out


# ---------------------------------------------------------------------------------- golden


def test_golden():
    md = leaderboard_markdown(synthetic_results())
    assert md == GOLDEN.read_text(encoding="utf-8"), (
        "leaderboard formatting changed; if intended, regenerate tests/golden/leaderboard.md "
        "and check it by eye"
    )


def test_independent_of_input_order():
    res = synthetic_results()
    assert leaderboard_markdown(res[::-1]) == leaderboard_markdown(res)
    assert leaderboard_markdown(res[2:] + res[:2]) == leaderboard_markdown(res)


def test_does_not_modify_its_input():
    res = synthetic_results()
    before = copy.deepcopy(res)
    leaderboard_markdown(res)
    assert res == before


# --------------------------------------------------------------------------- bold, ordering


def test_order_by_spl_ncns_then_name_and_privileged_apart():
    md = leaderboard_markdown(synthetic_results())
    main, _, priv = md.partition("Privileged (use the map; not comparable)")
    assert list(_rows(main)) == ["Ours", "DD-PPO", "Obstacle Avoider", "Random"]
    assert list(_rows(priv)) == ["Shortest-path oracle"]
    assert "**" not in "".join(_rows(priv)["Shortest-path oracle"])


def test_name_breaks_spl_ties():
    res = synthetic_results()[:2]
    res[0]["modes"]["ncns"] = copy.deepcopy(res[1]["modes"]["ncns"])  # Random == Ours
    assert list(_rows(leaderboard_markdown(res))) == ["Ours", "Random"]


def test_bold_best_per_column_with_ties():
    rows = _rows(leaderboard_markdown(synthetic_results()))
    bold = {m: [i for i, c in enumerate(cells) if "**" in c] for m, cells in rows.items()}
    # columns: SR cs, SPL cs, SR cns, SPL cns, SR ncns, SPL ncns
    assert bold["DD-PPO"] == [0]
    assert bold["Ours"] == [1, 2, 3, 4, 5]
    assert bold["Random"] == [4]  # 81.488 % and 81.49 % both print as 81.5 %: a tie
    assert bold["Obstacle Avoider"] == []
    assert bold["Shortest-path oracle"] == []  # privileged: never bold
    assert rows["Ours"][4] == "**81.5 %** [77.4, 85.2]"
    assert rows["Ours"][5] == "**0.602** [0.571, 0.633]"


def test_exact_ties_all_bold():
    res = synthetic_results()[:2]
    res[0]["modes"] = copy.deepcopy(res[1]["modes"])
    rows = _rows(leaderboard_markdown(res))
    assert all(c.startswith("**") for c in rows["Ours"] + rows["Random"])


def test_missing_modes_are_dashes():
    res = synthetic_results()
    res[1]["modes"].pop("cs")
    res[1]["modes"]["cns"]["spl"] = None
    rows = _rows(leaderboard_markdown(res))
    assert rows["Obstacle Avoider"][2:4] == ["\u2013", "\u2013"]
    assert rows["Ours"][0:2] == ["\u2013", "\u2013"]
    assert rows["Ours"][3] == "\u2013" and rows["Ours"][2].startswith("**90.4 %**")
    assert rows["DD-PPO"][1].startswith("**0.622**")  # best of C&S SPL once Ours lacks it


def test_no_privileged_block_without_oracles_and_header():
    md = leaderboard_markdown(synthetic_results()[:4])
    assert "Privileged" not in md
    header = md.splitlines()[2]
    for part in ("sos-procedural-v1", "test", "420 episodes", "sos-bench 0.1.0", SHA[:12]):
        assert part in header
    assert SHA[:13] not in md


def test_plain_episode_file_header():
    res = synthetic_results()
    for r in res:
        r["dataset"] = None
    assert "plain episode file" in leaderboard_markdown(res).splitlines()[2]


def test_duplicate_names_disambiguated():
    res = synthetic_results()[:2]
    extra = copy.deepcopy(res[0])
    extra["seed"] = 1
    rows = _rows(leaderboard_markdown([*res, extra]))
    assert "Random (seed 0)" in rows and "Random (seed 1)" in rows
    extra["seed"] = 0
    extra["policy"]["args"] = {"turn_prob": 0.5}
    rows = _rows(leaderboard_markdown([*res, extra]))
    assert "Random (turn_prob=0.5)" in rows and "Random ()" not in rows


def test_pipe_in_name_escaped():
    res = synthetic_results()[:1]
    res[0]["policy"]["name"] = "a|b"
    assert "| a\\|b |" in leaderboard_markdown(res)


# -------------------------------------------------------------------------------- refusals


def test_refuses_mismatched_sha256():
    res = synthetic_results()
    res[3]["episodes_sha256"] = "0" * 64
    with pytest.raises(ValueError, match=r"episodes_sha256.*DD-PPO") as e:
        leaderboard_markdown(res)
    assert isinstance(e.value, SosBenchError)


def test_refuses_different_episode_counts_and_datasets():
    res = synthetic_results()
    res[0]["episodes_evaluated"] = 100
    with pytest.raises(ValueError, match="Random"):
        leaderboard_markdown(res)
    res = synthetic_results()
    res[0]["dataset"]["split"] = "val"
    with pytest.raises(ValueError, match="dataset"):
        leaderboard_markdown(res)


def test_refuses_empty_and_invalid():
    with pytest.raises(ValueError, match="no results"):
        leaderboard_markdown([])
    res = synthetic_results()
    del res[1]["modes"]
    with pytest.raises(ValueError, match=r"results\[1\] \(Ours\).*modes"):
        leaderboard_markdown(res)
    res = synthetic_results()
    res[1]["modes"]["cs"]["sr"]["mean"] = float("nan")
    with pytest.raises(ValueError, match=r"modes\.cs\.sr\.mean"):
        leaderboard_markdown(res)


# ----------------------------------------------------------------------------------- files


def test_load_results_errors_name_the_file(tmp_path):
    with pytest.raises(ResultsError, match=r"nope\.json.*not found"):
        load_results([tmp_path / "nope.json"])
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ResultsError, match=r"bad\.json.*not valid JSON"):
        load_results([bad])
    partial = tmp_path / "partial.json"
    r = synthetic_results()[0]
    del r["episodes_sha256"]
    partial.write_text(json.dumps(r))
    with pytest.raises(ResultsError, match=r"partial\.json.*episodes_sha256"):
        load_results([partial])


def test_load_results_roundtrip(tmp_path):
    res = synthetic_results()
    assert load_results(_write(tmp_path, res)) == res


def test_check_leaderboard(tmp_path):
    paths = committed_results_copies(tmp_path, ("random", "obstacle-avoider", "oracle-navigation"))
    md = tmp_path / "leaderboard.md"
    assert not check_leaderboard(md, paths)  # missing
    text = write_leaderboard(md, paths)
    assert md.read_text(encoding="utf-8") == text
    assert check_leaderboard(md, paths)
    md.write_text(text.replace("|", "| ", 1), encoding="utf-8")
    assert not check_leaderboard(md, paths)
    md.write_text(text + "\n", encoding="utf-8")
    assert check_leaderboard(md, paths) is False  # one newline more; a plain bool
    md.write_text(text, encoding="utf-8")
    assert check_leaderboard(md, (p for p in paths)) is True  # any iterable, read once
    write_leaderboard(md, paths[:2])
    assert check_leaderboard(md, paths[:2]) and not check_leaderboard(md, paths)


def test_committed_leaderboard_matches_its_results_and_the_committed_split():
    import json
    from pathlib import Path

    from sos_bench.datasets import load_recipe
    from sos_bench.episodes import file_sha256

    root = Path(__file__).resolve().parents[1] / "leaderboards"
    results = sorted((root / "sos-procedural-v1-test").glob("*.json"))
    assert {p.stem for p in results} >= {
        "random",
        "obstacle-avoider",
        "oracle-navigation",
        "oracle-inspection",
    }
    assert check_leaderboard(root / "sos-procedural-v1-test.md", results)
    sha = file_sha256(load_recipe("sos-procedural-v1").split("test").committed_path)
    for path in results:
        data = json.loads(path.read_text())
        assert data["episodes_sha256"] == sha and data["episodes_evaluated"] == 420
    oracle = json.loads((root / "sos-procedural-v1-test" / "oracle-inspection.json").read_text())
    for mode in ("cs", "cns", "ncns"):
        assert oracle["modes"][mode]["sr"]["mean"] == 1.0
        assert oracle["modes"][mode]["spl"]["mean"] == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize(
    "dataset", ["sos-procedural-v1", "sos-procedural-v2", "sos-real-v1", "sos-surface-v1"]
)
def test_every_committed_leaderboard_matches_its_results_and_split(dataset):
    import json
    from pathlib import Path

    from sos_bench.datasets import load_recipe
    from sos_bench.episodes import file_sha256

    root = Path(__file__).resolve().parents[1] / "leaderboards"
    results = sorted((root / f"{dataset}-test").glob("*.json"))
    assert {p.stem for p in results} >= {"random", "oracle-navigation", "oracle-inspection", "sos"}
    assert check_leaderboard(root / f"{dataset}-test.md", results)
    split = load_recipe(dataset).split("test")
    sha = file_sha256(split.committed_path)
    for path in results:
        data = json.loads(path.read_text())
        assert data["episodes_sha256"] == sha
        assert data["episodes_evaluated"] == len(split.scenes) * split.episodes_per_scene
        assert data["episodes_file"] == f"{dataset}/test.parquet"  # no machine path
        if data["policy"]["id"] == "oracle-inspection":
            for mode in ("cs", "cns", "ncns"):
                assert data["modes"][mode]["sr"]["mean"] == 1.0
                assert data["modes"][mode]["spl"]["mean"] == pytest.approx(1.0, abs=1e-9)


def test_learned_rows_carry_how_they_were_trained():
    results = synthetic_results()
    results[1]["policy"]["training"] = "PPO; inspection reward; 1,750,008 steps; seed 0"
    results[3]["policy"]["training"] = "DAgger | then PPO; 2,000,000 steps"
    md = leaderboard_markdown(results)
    notes = md[md.index("Training of the learned rows:") :].splitlines()
    assert notes[2] == "- Ours: PPO; inspection reward; 1,750,008 steps; seed 0"
    assert notes[3] == "- DD-PPO: DAgger \\| then PPO; 2,000,000 steps"  # in the table's order
    assert "Training of the learned rows" not in leaderboard_markdown(synthetic_results())


# -------------------------------------------------------------------------------- per scene

PER_SCENE_GOLDEN = Path(__file__).parent / "golden" / "leaderboard-per-scene.md"


def _scene(sr, spl, episodes=30):
    return {**_mode(sr, spl), "episodes": episodes}


def synthetic_per_scene_results():
    """Random, Ours and the oracle with per-scene blocks in NC&NS only (C&S and C&NS have
    none, so they get no table); Random lacks the scene `office`."""
    random, ours, _, _, oracle = synthetic_results()
    random["per_scene"] = {"ncns": {"house": _scene((0.8, 0.6, 0.95), (0.03, 0.0, 0.06))}}
    ours["per_scene"] = {
        "ncns": {
            "house": _scene((0.9, 0.8, 1.0), (0.65, 0.55, 0.75)),
            "office": _scene((0.7333, 0.5667, 0.9), (0.5, 0.39, 0.61)),
        }
    }
    oracle["per_scene"] = {
        "ncns": {
            "house": _scene((1.0, 1.0, 1.0), (0.97, 0.96, 0.98)),
            "office": _scene((1.0, 1.0, 1.0), (0.96, 0.95, 0.97)),
        }
    }
    return [random, ours, oracle]


def test_per_scene_golden():
    md = per_scene_markdown(synthetic_per_scene_results())
    assert md == PER_SCENE_GOLDEN.read_text(encoding="utf-8"), (
        "per-scene formatting changed; if intended, regenerate "
        "tests/golden/leaderboard-per-scene.md and check it by eye"
    )


def test_per_scene_rows_columns_and_totals():
    res = synthetic_per_scene_results()
    md = per_scene_markdown(res)
    assert per_scene_markdown(res[::-1]) == md
    assert "(C&S)" not in md and "(C&NS)" not in md
    sr = md.split("## SR (NC&NS)")[1].split("## SPL (NC&NS)")[0]
    lines = [line for line in sr.splitlines() if line.startswith("| ")]
    # columns: the leaderboard's order, the privileged oracle last and marked
    assert lines[0] == ("| Scene | Episodes | Ours | Random | Shortest-path oracle \u2020 |")
    assert (
        lines[1] == "| house | 30 | 90.0 % [80.0, 100.0] | 80.0 % [60.0, 95.0] | "
        "100.0 % [100.0, 100.0] |"
    )
    assert lines[2].startswith("| office | 30 | 73.3 % [56.7, 90.0] | \u2013 | ")
    # the last row is the leaderboard's cell of the mode
    assert lines[3].startswith("| All scenes | 420 | 81.5 % [77.4, 85.2] | 81.5 % [77.4, 85.2]")


def test_per_scene_check_and_cli(tmp_path):
    from click.testing import CliRunner

    from sos_bench.cli import main

    paths = committed_results_copies(tmp_path, ("random", "oracle-navigation"))
    md = tmp_path / "per-scene.md"
    text = write_leaderboard(md, paths, per_scene=True)
    assert text.startswith("# sos-bench results per scene")
    assert check_leaderboard(md, paths, per_scene=True)
    assert not check_leaderboard(md, paths)
    runner = CliRunner()
    ok = runner.invoke(
        main, ["leaderboard", *map(str, paths), "--per-scene", "--check", "--out", str(md)]
    )
    assert ok.exit_code == 0, ok.output
    md.write_text(text.replace("procedural-3000", "procedural-3001", 1), encoding="utf-8")
    bad = runner.invoke(
        main, ["leaderboard", *map(str, paths), "--per-scene", "--check", "--out", str(md)]
    )
    assert bad.exit_code == 1 and "--per-scene --out" in bad.output
    both = runner.invoke(
        main, ["leaderboard", *map(str, paths), "--per-scene", "--separate-tables"]
    )
    assert both.exit_code == 2 and "do not go together" in both.output


def test_the_committed_per_building_table_matches_the_real_results():
    root = Path(__file__).resolve().parents[1]
    results = sorted((root / "leaderboards" / "sos-real-v1-test").glob("*.json"))
    assert len(results) == 6
    assert check_leaderboard(
        root / "docs" / "real-buildings-per-building.md", results, per_scene=True
    ), (
        "rebuild it with: sos-bench leaderboard leaderboards/sos-real-v1-test/*.json "
        "--per-scene --out docs/real-buildings-per-building.md"
    )
