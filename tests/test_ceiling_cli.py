"""--ceiling on the command line: scenes commands and generate, recorded and reloaded."""

import json

from click.testing import CliRunner
from shared_scenes import SCENES

from sos_bench.cli import main
from sos_bench.episodes import read_episodes
from sos_bench.episodes.resolve import load_episode_scene

DEPOT = SCENES / "nav2_depot" / "depot.yaml"  # a small 2D (ROS) map: 311 x 608 cells


def _info(*args):
    r = CliRunner().invoke(main, ["scenes", "info", str(DEPOT), "--json", *args])
    assert r.exit_code == 0, r.output
    return json.loads(r.output)


def test_scenes_info_takes_the_ceiling_option():
    auto, none, high = _info(), _info("--ceiling", "none"), _info("--ceiling", "3.2")
    assert auto["triangles"] == none["triangles"] + 2 == high["triangles"] + 0
    r = CliRunner().invoke(main, ["scenes", "info", str(DEPOT), "--ceiling", "low"])
    assert r.exit_code == 2 and "invalid ceiling" in r.output


def test_generate_records_a_non_default_ceiling_and_evaluation_reloads_it(tmp_path):
    out = tmp_path / "eps.parquet"
    r = CliRunner().invoke(
        main,
        [
            "generate",
            "--scene",
            str(DEPOT),
            "--episodes-per-scene",
            "2",
            "--ceiling",
            "none",
            "--out",
            str(out),
            "--workers",
            "1",
            "--quiet",
        ],
    )
    assert r.exit_code == 0, r.output
    _, meta = read_episodes(out)
    ((scene_id, entry),) = meta.scenes.items()
    assert entry["ceiling"] == "none"
    scene = load_episode_scene(meta, scene_id, episodes_path=out)
    assert scene.sha256 == entry["sha256"] == scene.source_sha256
    # an entry without "ceiling" but the sha256 of the file alone (a set generated before
    # default ceilings) loads as it was generated: without one
    del entry["ceiling"]
    assert load_episode_scene(meta, scene_id, episodes_path=out).sha256 == entry["sha256"]
