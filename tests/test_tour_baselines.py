"""The baselines on tour episodes (issue 29): oracle-tour scores SR 100 % and tour SPL 1.000 in
every mode (generator, simulator and visibility agree), oracle-greedy walks exactly the greedy
tour, every single-target baseline runs unchanged, and the pictures draw every target.

Episodes: generated here on procedural:3 by the tour generator (point targets, K = 2..5, and
surface targets, K = 3)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_checks import one_line_error
from click.testing import CliRunner

from sos_bench.cli import main
from sos_bench.episodes import read_episodes
from sos_bench.evaluate import EvaluationRequest, evaluate
from sos_bench.policies import load_policy

MODES = ("cs", "cns", "ncns")
SCENE = "procedural:3"


def _generate(folder, name, *args):
    out = folder / name
    result = CliRunner().invoke(
        main,
        ["generate", "--scene", SCENE, "--seed", "5", "--workers", "1", "--out", str(out), *args],
    )
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def tour_files(tmp_path_factory):
    """{kind: tour episode file}: 4 point-target episodes (K = 2, 3, 4, 5) and 2 surface-target
    episodes (K = 3) of procedural:3."""
    folder = tmp_path_factory.mktemp("tours")
    return {
        "point": _generate(
            folder, "point.parquet", "--targets", "2,3,4,5", "--episodes-per-scene", "4"
        ),
        "surface": _generate(
            folder,
            "surface.parquet",
            "--targets",
            "3",
            "--target-kind",
            "surface",
            "--episodes-per-scene",
            "2",
        ),
    }


def _evaluate(episodes, policy, out, modes=MODES, **kwargs):
    evaluate(
        EvaluationRequest(policy=policy, policy_args={}, episodes=episodes, modes=modes, **kwargs),
        out,
        workers=1,
        progress=False,
    )
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def oracle_files(tour_files, tmp_path_factory):
    """{(kind, oracle): results file}, every mode, the point set with trajectories."""
    folder = tmp_path_factory.mktemp("oracle-results")
    files = {}
    for kind, path in tour_files.items():
        for oracle in ("oracle-tour", "oracle-greedy"):
            out = folder / f"{kind}-{oracle}.json"
            _evaluate(path, oracle, out, trajectories=kind == "point")
            files[(kind, oracle)] = out
    return files


@pytest.fixture(scope="module")
def oracle_results(oracle_files):
    """{(kind, oracle): results dict} of ``oracle_files``."""
    return {key: json.loads(path.read_text()) for key, path in oracle_files.items()}


@pytest.mark.parametrize("kind", ["point", "surface"])
def test_oracle_tour_sees_every_target_along_the_shortest_tour(oracle_results, tour_files, kind):
    episodes, _ = read_episodes(tour_files[kind])
    by_id = {e.episode_id: e for e in episodes}
    assert {e.target_count for e in episodes} == ({2, 3, 4, 5} if kind == "point" else {3})
    res = oracle_results[(kind, "oracle-tour")]
    assert res["privileged"] is True
    for mode in MODES:
        block = res["modes"][mode]
        assert block["sr"]["mean"] == 1.0, mode
        assert block["progress"]["mean"] == 1.0, mode
        # the tolerance of the inspection oracle's check (tests/test_evaluate.py)
        assert block["tour_spl"]["mean"] == pytest.approx(1.0, abs=1e-9), mode
        assert block["collisions"]["mean"] == 0.0
    for row in res["episodes"]:
        ep = by_id[row["episode_id"]]
        assert row["outcome"] == "success" and row["targets_seen"] == ep.target_count
        assert row["path_length"] <= ep.tour_length + 1e-9
        assert row["tour_spl"] == pytest.approx(1.0, abs=1e-9)
        assert row["steps"] <= ep.max_steps


@pytest.mark.parametrize("kind", ["point", "surface"])
def test_oracle_greedy_walks_the_greedy_tour(oracle_results, tour_files, kind):
    episodes, _ = read_episodes(tour_files[kind])
    by_id = {e.episode_id: e for e in episodes}
    res = oracle_results[(kind, "oracle-greedy")]
    assert res["privileged"] is True
    for row in res["episodes"]:
        ep = by_id[row["episode_id"]]
        assert row["success"], row
        # it sees each target no later than the greedy tour's goal for it: never a longer walk
        assert row["path_length"] <= ep.greedy_length + 1e-9
        assert row["tour_spl"] == pytest.approx(
            ep.tour_length / max(row["path_length"], ep.tour_length)
        )
    if kind == "point":  # on this set the order matters: greedy walks farther somewhere
        assert res["modes"]["ncns"]["tour_spl"]["mean"] < 0.95


@pytest.mark.parametrize("episode_id", ["hospital_floor1_collision:0002", "intel:0002"])
def test_oracle_tour_sees_a_target_exactly_at_the_sensor_range(episode_id):
    """Two goals of the committed test split see a target from exactly the sensor range (5 m:
    100 cells, and 28 x 96 cells); the robot reaches a goal only to rounding, and the oracle
    nudges 1e-10 m closer (oracles.NUDGE) where facing the target was not enough."""
    from sos_bench.baselines.oracles import NUDGE
    from sos_bench.datasets import load_recipe
    from sos_bench.evaluate import run_episode
    from sos_bench.report.episode_view import load_scene_context

    path = load_recipe("sos-tour-v1").split("test").committed_path
    episodes, metadata = read_episodes(path)
    ep = next(e for e in episodes if e.episode_id == episode_id)
    context = load_scene_context(metadata, ep.scene_id, episodes_path=path)
    goals = np.asarray(ep.tour_goals)
    ranges = np.hypot(*(ep.target_positions[None, :, :2] - goals[:, None]).T)
    assert np.isclose(ranges, metadata.spec.sensor_range, rtol=0, atol=1e-12).any()
    row = run_episode(context, load_policy("oracle-tour"), ep, "ncns", 0)
    assert row["success"], row
    assert ep.tour_length <= row["path_length"] <= ep.tour_length + ep.target_count * NUDGE


@pytest.mark.parametrize("policy", ["random", "obstacle-avoider", "sos"])
def test_single_target_baselines_run_unchanged_on_tours(tour_files, tmp_path, policy):
    """Through the single-target keys (the nearest unseen target): the first two episodes
    (K = 2 and 3), NC&NS."""
    episodes, _ = read_episodes(tour_files["point"])
    res = _evaluate(
        tour_files["point"], policy, tmp_path / "r.json", modes=("ncns",), max_episodes_per_scene=2
    )
    assert res["privileged"] is False
    rows = res["episodes"]
    assert sorted(r["episode_id"] for r in rows) == sorted(e.episode_id for e in episodes[:2])
    for row in rows:
        assert 0 <= row["targets_seen"] <= row["target_count"]
        assert row["steps"] <= row["max_steps"]


def test_tour_oracles_refuse_single_target_episodes(episode_set, tmp_path):
    single = episode_set([SCENE], 1, seed=5)
    args = ["--policy", "oracle-tour", "--episodes", str(single), "--out", str(tmp_path / "r")]
    result = CliRunner().invoke(main, ["evaluate", *args, "--quiet", "--workers", "1"])
    one_line_error(result, "tour episodes only")
    assert load_policy("oracle-greedy").privileged and load_policy("oracle-tour").privileged


# ------------------------------------------------------------------------------------ pictures


def test_tour_picture_draws_every_target_and_the_seen_marks(tour_files, oracle_results, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from sos_bench.plots import draw_episode, new_top_down_axes
    from sos_bench.report.episode_view import load_episode_view

    episodes, _ = read_episodes(tour_files["point"])
    ep = max(episodes, key=lambda e: e.target_count)
    view = load_episode_view(tour_files["point"], ep.episode_id)
    assert view.goal_set.shape == (ep.target_count, *view.context.grid.shape)
    assert [int(g.sum()) for g in view.goal_set] == list(ep.visible_cell_counts)
    row = next(
        r
        for r in oracle_results[("point", "oracle-tour")]["episodes"]
        if r["episode_id"] == ep.episode_id and r["mode"] == "ncns"
    )
    poses = np.repeat(np.asarray(ep.tour_path)[:1], row["steps"] + 1, axis=0)
    fig, ax = new_top_down_axes(view.context.grid)
    draw_episode(
        ax,
        view.context.grid,
        ep,
        view.goal_set,
        trajectories={"run": poses},
        seen_steps={"run": row["first_seen_steps"]},
    )
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    for k in range(ep.target_count):
        assert any(label.startswith(f"T{k + 1} (") for label in labels), labels
    assert any(label.startswith(f"shortest tour ({ep.tour_length:.2f} m") for label in labels)
    rings = [line for line in ax.lines if line.get_marker() == "o" and line.get_mfc() == "none"]
    assert len(rings) == ep.target_count + 1  # one per target seen, and the legend's
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_show_draws_a_tour_episode_with_a_run(tour_files, oracle_files, tmp_path):
    episodes, _ = read_episodes(tour_files["point"])
    ep = episodes[0]
    results = oracle_files[("point", "oracle-tour")]
    out = tmp_path / "tour.png"
    result = CliRunner().invoke(
        main,
        [
            "show",
            str(tour_files["point"]),
            "--episode",
            ep.episode_id,
            "--results",
            str(results),
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000


def test_report_of_tour_results(tour_files, oracle_files, tmp_path):
    """The report's index holds the tour table and footnote; an episode page the tour's ground
    truth, a ring per target a run saw and the targets each run saw."""
    from sos_bench.leaderboard import TOUR_FOOTNOTE
    from sos_bench.report import build_report
    from sos_bench.report.pages import esc

    files = [oracle_files[("point", o)] for o in ("oracle-tour", "oracle-greedy")]
    ep = max(read_episodes(tour_files["point"])[0], key=lambda e: e.target_count)
    site = build_report(files, tmp_path / "site", worst=0, episode_ids=[ep.episode_id])
    index = site.index.read_text()
    assert "Tour SPL (NC&amp;NS)" in index and "Order regret" in index
    assert esc(TOUR_FOOTNOTE.split(".")[0], quote=False) in index
    page = next(site.out.glob("*/episode-*.html"))
    assert page.name == f"episode-{ep.episode_id.replace(':', '-')}.html"
    html = page.read_text()
    assert f"{ep.target_count} targets; shortest tour {ep.tour_length:.2f} m" in html
    assert html.count('class="seen-mark"') == 2 * len(MODES) * ep.target_count  # 2 oracles
    assert f"{ep.target_count}/{ep.target_count} (" in html  # Seen (order)
