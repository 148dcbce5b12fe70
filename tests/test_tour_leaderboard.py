"""The tour leaderboard (results of tour episodes, issue 29): a golden file, the per-K table
recomputed from the rows, the oracles listed apart, and the single-target table unchanged."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from sos_bench.leaderboard import (
    FOOTNOTE,
    PRIVILEGED_TITLE,
    TOUR_FOOTNOTE,
    is_tour_result,
    leaderboard_markdown,
    per_k_blocks,
)
from sos_bench.metrics import aggregate

GOLDEN = Path(__file__).parent / "golden" / "leaderboard-tour.md"
SHA = "5d0c3b9e8a7f6e5d4c3b2a1908f7e6d5c4b3a29180f7e6d5c4b3a29180f7e6d5"
MODES = ("cs", "cns", "ncns")
SCENES = ("aces", "intel", "fr079")
COUNTS = (2, 3, 4, 5)


def _row(
    rng: np.random.Generator, episode: int, mode: str, skill: float, oracle: float | None
) -> dict:
    """A plausible tour row: K from the episode index, each target seen with probability
    ``skill`` (an oracle: every one, its path ``oracle`` times the shortest tour), lengths and
    metrics consistent with each other."""
    k = COUNTS[episode % len(COUNTS)]
    seen = k if oracle is not None else int(rng.binomial(k, skill))
    order = [int(t) for t in rng.permutation(k)[:seen]]
    first = [-1] * k
    for step, t in enumerate(order):
        first[t] = 5 + 7 * step
    success = seen == k
    tour = 3.0 + k
    path = tour * (oracle if oracle is not None else 1.0 + rng.uniform(0.1, 1.5))
    spl = tour / max(path, tour) if success else 0.0
    progress = seen / k
    seen_length = tour * seen / k
    ppl = progress * (seen_length / max(path, seen_length) if seen_length > 0 else 1.0)
    return {
        "episode_id": f"tour-{episode:04d}",
        "scene_id": SCENES[episode % len(SCENES)],
        "mode": mode,
        "success": success,
        "spl": spl,
        "soft_spl": None,
        "path_length": path,
        "steps": 60,
        "collisions": 0 if oracle is not None else int(rng.integers(0, 4)),
        "outcome": "success" if success else "timeout",
        "target_count": k,
        "targets_seen": seen,
        "seen_order": order,
        "first_seen_steps": first,
        "progress": progress,
        "tour_spl": spl,
        "ppl": ppl,
        "order_regret": (
            (oracle - 1.0 if oracle is not None else float(rng.uniform(0.0, 0.3)))
            if success
            else None
        ),
        "max_steps": 100,
    }


def _result(pid: str, name: str, skill: float, seed: int, *, oracle: float | None = None) -> dict:
    rng = np.random.default_rng(seed)
    rows = [_row(rng, e, m, skill, oracle) for m in MODES for e in range(24)]
    return {
        "results_schema_version": "2",
        "sos_bench_version": "0.1.0",
        "git_hash": "abc123",
        "episodes_sha256": SHA,
        "episodes_requested": 24,
        "episodes_evaluated": 24,
        "dataset": {"name": "sos-tour-v1", "split": "test", "schema_version": "3"},
        "policy": {"id": pid, "args": {}, "name": name},
        "privileged": oracle is not None,
        "seed": 0,
        "max_steps": 100,
        "modes": {m: aggregate([r for r in rows if r["mode"] == m], seed=0) for m in MODES},
        "episodes": rows,
    }


def tour_results() -> list[dict]:
    return [
        _result("random", "Random", 0.1, 1),
        _result("obstacle-avoider", "Obstacle Avoider", 0.6, 2),
        _result("sos", "SOS", 0.8, 3),
        _result("oracle-greedy", "Oracle (greedy tour)", 1.0, 4, oracle=1.08),
        _result("oracle-tour", "Oracle (shortest tour)", 1.0, 5, oracle=1.0),
    ]


def _tables(md: str) -> dict[str, str]:
    """{section title: its text} of the '## ' sections."""
    parts = md.split("\n## ")[1:]
    return {p.split("\n", 1)[0]: p for p in parts}


def _names(section: str) -> list[str]:
    return [
        line.split(" | ")[0].strip("| ")
        for line in section.splitlines()
        if line.startswith("| ") and not line.startswith("| Method")
    ]


def test_golden():
    md = leaderboard_markdown(tour_results())
    assert md == GOLDEN.read_text(encoding="utf-8"), (
        "tour leaderboard formatting changed; if intended, regenerate "
        "tests/golden/leaderboard-tour.md and check it by eye"
    )


def test_sections_rows_and_oracles_apart():
    md = leaderboard_markdown(tour_results())
    sections = _tables(md)
    assert list(sections) == [
        "All episodes: SR and tour SPL",
        "All episodes: progress, PPL and order regret",
        "By number of targets K (NC&NS)",
    ]
    for section in sections.values():
        plain, _, privileged = section.partition(PRIVILEGED_TITLE)
        assert _names(plain) == ["SOS", "Obstacle Avoider", "Random"]  # tour SPL, best first
        assert _names(privileged) == ["Oracle (shortest tour)", "Oracle (greedy tour)"]
        assert "**" not in privileged
    header = sections["By number of targets K (NC&NS)"].splitlines()[2]
    assert [c.strip() for c in header.strip("|").split("|")][1:] == [
        f"{m} (K = {k})" for k in COUNTS for m in ("SR", "Tour SPL")
    ]
    assert md.endswith(TOUR_FOOTNOTE + "\n") and FOOTNOTE not in md


def test_per_k_cells_are_the_rows_of_that_k():
    result = tour_results()[2]
    blocks = per_k_blocks(result)
    assert list(blocks) == list(COUNTS)
    for k, block in blocks.items():
        rows = [r for r in result["episodes"] if r["mode"] == "ncns" and r["target_count"] == k]
        assert block["episodes"] == len(rows) == 6
        assert block["sr"]["mean"] == np.mean([r["success"] for r in rows])
        assert block["tour_spl"]["mean"] == np.mean([r["tour_spl"] for r in rows])
    section = _tables(leaderboard_markdown(tour_results()))["By number of targets K (NC&NS)"]
    sos = next(line for line in section.splitlines() if line.startswith("| SOS |"))
    sr_k2 = blocks[2]["sr"]["mean"] * 100
    assert sos.split(" | ")[1].strip("*").startswith(f"{sr_k2:.1f} %")


def test_independent_of_input_order_and_pure():
    res = tour_results()
    before = copy.deepcopy(res)
    assert leaderboard_markdown(res[::-1]) == leaderboard_markdown(res)
    assert res == before


def test_single_target_results_keep_their_table():
    res = tour_results()
    assert all(is_tour_result(r) for r in res)
    single = copy.deepcopy(res[0])
    for block in single["modes"].values():
        for key in ("progress", "tour_spl", "ppl", "order_regret"):
            block.pop(key)
    assert not is_tour_result(single)
    md = leaderboard_markdown([single])
    assert "## " not in md and md.endswith(FOOTNOTE + "\n")


def test_the_committed_tour_leaderboard_matches_its_results_and_split():
    """leaderboards/sos-tour-v1-test.md is the table of its results files, every one made on
    the committed test split; the tour oracle scores SR 100 % and tour SPL 1.000 in every mode
    there (the check that generator, simulator and visibility agree on the real buildings)."""
    import json

    from sos_bench.datasets import load_recipe
    from sos_bench.episodes import file_sha256
    from sos_bench.leaderboard import check_leaderboard

    root = Path(__file__).resolve().parents[1] / "leaderboards"
    results = sorted((root / "sos-tour-v1-test").glob("*.json"))
    assert {p.stem for p in results} >= {"oracle-tour", "oracle-greedy", "random", "sos"}
    assert check_leaderboard(root / "sos-tour-v1-test.md", results)
    split = load_recipe("sos-tour-v1").split("test")
    sha = file_sha256(split.committed_path)
    for path in results:
        data = json.loads(path.read_text())
        assert data["episodes_sha256"] == sha
        assert data["episodes_evaluated"] == len(split.scenes) * split.episodes_per_scene
        assert data["episodes_file"] == "sos-tour-v1/test.parquet"  # no machine path
        assert sorted(data["modes"]) == sorted(MODES)
        if data["policy"]["id"] == "oracle-tour":
            for mode in MODES:
                assert data["modes"][mode]["sr"]["mean"] == 1.0
                assert data["modes"][mode]["tour_spl"]["mean"] == pytest.approx(1.0, abs=1e-9)
