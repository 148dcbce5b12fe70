"""The demo as a library function, and the one episode-picture pipeline that it and `show` share."""

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from sos_bench.cli import main
from sos_bench.demo import DEMO_POLICIES, run_demo
from sos_bench.episodes import read_episodes
from sos_bench.errors import SosBenchError
from sos_bench.report.episode_view import load_episode_view, save_view_picture
from sos_bench.results import trajectory_overlays

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """The demo on a one-scene, one-episode recipe that has no committed split (so it generates)."""
    root = tmp_path_factory.mktemp("demo")
    recipes = root / "recipes"
    recipes.mkdir()
    (recipes / "sos-procedural-v1.json").write_text(
        json.dumps(
            {
                "name": "sos-procedural-v1",
                "scenes_root": None,
                "splits": {
                    "test": {"scenes": ["procedural:3"], "episodes_per_scene": 1, "seed": 5}
                },
            }
        )
    )
    lines = []
    # module scope: conftest's per-test cache folder is not set yet, so name one here
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SOS_BENCH_DATASETS", str(recipes))
        mp.setenv("SOS_BENCH_CACHE", str(root / "cache"))
        outputs = run_demo(
            seed=4, episodes_per_scene=1, workers=1, out_dir=root / "out", echo=lines.append
        )
    return outputs, lines, root / "out"


def test_run_demo_writes_what_it_reports(demo_run):
    outputs, lines, out = demo_run
    assert outputs.scene_picture == out / "procedural-4.png"
    assert outputs.episodes == out / "sos-procedural-v1-test.parquet"
    assert outputs.leaderboard == out / "leaderboard.md"
    assert outputs.results == tuple(out / "results" / f"{p}.json" for p in DEMO_POLICIES)
    for path in (outputs.scene_picture, outputs.episode_picture):
        assert path.read_bytes()[:8] == PNG
    assert outputs.report == out / "report" / "index.html" and outputs.report.exists()
    assert any(line.startswith("generating the test split into") for line in lines)
    assert lines[-2:] == [f"wrote {out / 'episode.png'}", f"wrote the report: {outputs.report}"]
    table = outputs.leaderboard.read_text()
    assert ("\n" + table) in lines and table.count("\n|") >= len(DEMO_POLICIES)


def test_trajectory_overlays_label_each_method(demo_run):
    outputs, _, _ = demo_run
    episode = read_episodes(outputs.episodes)[0][0]
    overlays = trajectory_overlays(outputs.results[1:3], episode.episode_id, "ncns")
    assert len(overlays) == 2
    for overlay in overlays:
        assert overlay.label.endswith(" m)") and overlay.label.startswith(overlay.method)
        assert overlay.poses.ndim == 2 and overlay.poses.shape[1] == 3
    with pytest.raises(SosBenchError, match="no trajectory for episode 'nope' in mode ncns"):
        trajectory_overlays(outputs.results[:1], "nope", "ncns")


def test_show_draws_the_picture_of_the_episode_view(demo_run, tmp_path):
    outputs, _, _ = demo_run
    episodes, _ = read_episodes(outputs.episodes)
    ep = episodes[0]
    results = [str(p) for p in outputs.results[1:3]]
    r = CliRunner().invoke(
        main,
        [
            "show",
            str(outputs.episodes),
            "--episode",
            ep.episode_id,
            "--out",
            str(tmp_path / "cli.png"),
            "--mode",
            "cs",
            *[a for p in results for a in ("--results", p)],
        ],
    )
    assert r.exit_code == 0, r.output
    view = load_episode_view(outputs.episodes, ep.episode_id)
    overlays = trajectory_overlays([Path(p) for p in results], ep.episode_id, "cs")
    save_view_picture(view, tmp_path / "lib.png", overlays=overlays, title=view.title)
    assert (tmp_path / "cli.png").read_bytes() == (tmp_path / "lib.png").read_bytes()


def test_the_first_scenes_of_the_committed_split_are_its_rows(tmp_path):
    """`demo --scenes N`: the episodes of the first N scenes of the committed split, unchanged."""
    from sos_bench.datasets import load_recipe
    from sos_bench.demo import first_scenes

    committed = load_recipe("sos-procedural-v1").split("test").committed_file()
    episodes, meta = read_episodes(committed)
    path = first_scenes(committed, 2, tmp_path)
    subset, subset_meta = read_episodes(path)
    wanted = list(dict.fromkeys(e.scene_id for e in episodes))[:2]
    assert subset == [e for e in episodes if e.scene_id in wanted] and len(subset) == 60
    assert sorted(subset_meta.scenes) == sorted(wanted)
    assert subset_meta.spec == meta.spec and subset_meta.generator == meta.generator
