"""Trust, round two (issue 28): no command writes over one of its inputs or over a file of
another kind, and the bad inputs found by trying the tool as a new user are one line each.

docs/reliability.md lists each guarantee with the test here that shows it.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from cli_checks import one_line_error
from click.testing import CliRunner

from sos_bench.cli import main

ROOT = Path(__file__).resolve().parents[1]
TEST_SPLIT = ROOT / "datasets" / "sos-procedural-v1" / "test.parquet"
COMMITTED_RESULTS = ROOT / "leaderboards" / "sos-procedural-v1-test"


@pytest.fixture(scope="module")
def two_episodes(tmp_path_factory):
    """Two episodes of one scene of the committed v1 test split, as their own file."""
    from sos_bench.episodes import read_episodes
    from sos_bench.episodes.io import write_episodes
    from sos_bench.episodes.schema import EpisodeSetMetadata

    episodes, meta = read_episodes(TEST_SPLIT)
    scene = sorted({e.scene_id for e in episodes})[0]
    keep = [e for e in episodes if e.scene_id == scene][:2]
    path = tmp_path_factory.mktemp("two") / "two.parquet"
    write_episodes(
        path,
        keep,
        EpisodeSetMetadata(
            spec=meta.spec, generator=meta.generator, scenes={scene: meta.scenes[scene]}
        ),
    )
    return path


def _evaluate_cli(episodes, out, *extra):
    return CliRunner().invoke(
        main,
        [
            "evaluate",
            "--policy",
            "random",
            "--episodes",
            str(episodes),
            "--mode",
            "ncns",
            "--max-steps",
            "5",
            "--workers",
            "1",
            "--quiet",
            "--out",
            str(out),
            *extra,
        ],
    )


def test_evaluate_never_writes_over_its_episode_file(two_episodes, tmp_path, no_work):
    episodes = tmp_path / "eps.parquet"
    shutil.copy(two_episodes, episodes)
    before = episodes.read_bytes()
    result = _evaluate_cli(episodes, episodes)
    one_line_error(result, str(episodes), "is not a results file")
    assert episodes.read_bytes() == before
    assert not list(tmp_path.glob("*.parts")) and not list(tmp_path.glob("*.lock"))


def test_evaluate_never_writes_over_a_scene_file(two_episodes, tmp_path, no_work):
    scene = tmp_path / "building.obj"
    scene.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    before = scene.read_bytes()
    one_line_error(_evaluate_cli(two_episodes, scene), str(scene), "is not a results file")
    assert scene.read_bytes() == before


def test_evaluate_replaces_its_own_earlier_results(two_episodes, tmp_path):
    out = tmp_path / "r.json"
    first = _evaluate_cli(two_episodes, out)
    assert first.exit_code == 0, first.output
    second = _evaluate_cli(two_episodes, out, "--seed", "1")
    assert second.exit_code == 0, second.output
    assert json.loads(out.read_text())["seed"] == 1


def test_generate_never_writes_over_a_file_that_is_not_an_episode_file(tmp_path, no_work):
    results = tmp_path / "results.parquet"  # e.g. a trajectories file, or any other Parquet
    shutil.copy(COMMITTED_RESULTS / "random.json", results)
    before = results.read_bytes()
    result = CliRunner().invoke(
        main,
        [
            "generate",
            "--scene",
            "procedural:3",
            "--episodes-per-scene",
            "1",
            "--quiet",
            "--out",
            str(results),
        ],
    )
    one_line_error(result, str(results), "is not an episode file")
    assert results.read_bytes() == before


def test_leaderboard_never_writes_over_a_results_file(tmp_path):
    a, b = (tmp_path / "random.json", tmp_path / "oracle.json")
    shutil.copy(COMMITTED_RESULTS / "random.json", a)
    shutil.copy(COMMITTED_RESULTS / "oracle-inspection.json", b)
    before = b.read_bytes()
    result = CliRunner().invoke(main, ["leaderboard", str(a), "--out", str(b)])
    one_line_error(result, str(b), "is not a markdown table")
    assert b.read_bytes() == before
    table = tmp_path / "table.md"
    for _ in range(2):  # an earlier table is replaced
        result = CliRunner().invoke(main, ["leaderboard", str(a), "--out", str(table)])
        assert result.exit_code == 0, result.output


def test_report_under_a_file_is_one_line(tmp_path):
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    result = CliRunner().invoke(
        main, ["report", str(COMMITTED_RESULTS / "random.json"), "--out", str(a_file / "site")]
    )
    one_line_error(result, "a-file", "not a folder")


def test_a_lock_that_cannot_be_created_is_one_line(two_episodes, tmp_path, no_work):
    out = tmp_path / "r.json"
    (tmp_path / "r.json.lock").mkdir()  # the lock's path is taken by a folder
    one_line_error(_evaluate_cli(two_episodes, out), "r.json.lock")


def test_show_with_results_copied_without_trajectories_is_one_line(two_episodes, tmp_path):
    out = tmp_path / "r.json"
    assert _evaluate_cli(two_episodes, out, "--trajectories").exit_code == 0
    copied = tmp_path / "copy"
    copied.mkdir()
    shutil.copy(out, copied / "r.json")
    episode_id = json.loads(out.read_text())["episodes"][0]["episode_id"]
    result = CliRunner().invoke(
        main,
        [
            "show",
            str(two_episodes),
            "--episode",
            episode_id,
            "--results",
            str(copied / "r.json"),
            "--out",
            str(tmp_path / "x.png"),
        ],
    )
    one_line_error(result, "r.trajectories.parquet", "is missing", "--trajectories")


def test_results_of_other_conditions_are_named_in_full(tmp_path):
    a, b = (tmp_path / "a.json", tmp_path / "b.json")
    shutil.copy(COMMITTED_RESULTS / "random.json", a)
    data = json.loads((COMMITTED_RESULTS / "obstacle-avoider.json").read_text())
    data["conditions"] = {
        "visibility": "geometric",
        "depth_noise": "kinect",
        "actuation_noise": "locobot",
    }
    b.write_text(json.dumps(data))
    result = CliRunner().invoke(main, ["leaderboard", str(a), str(b)])
    line = one_line_error(result, "differ in conditions", "--separate-tables")
    assert '"actuation_noise": "locobot"' in line and '"depth_noise": "kinect"' in line


def test_one_episode_per_scene_gives_an_interval_of_nonzero_width():
    from sos_bench.metrics import bootstrap_ci

    rng = np.random.default_rng(0)
    values = rng.random(14)
    scenes = [f"scene-{i}" for i in range(14)]  # one episode per scene
    est, low, high = bootstrap_ci(values, scenes, seed=0)
    assert low < est < high
    # exactly the unstratified bootstrap, the honest fallback
    assert (est, low, high) == bootstrap_ci(values, None, seed=0)
    # strata of two or more stay stratified: another interval than the pooled one
    two_each = [f"scene-{i // 2}" for i in range(14)]
    assert bootstrap_ci(values, two_each, seed=0) != bootstrap_ci(values, None, seed=0)


def _edited_split(tmp_path, column, change, row=3):
    """The committed v1 test split with one value of ``column`` in ``row`` changed (the rest of
    the file, its metadata included, as committed)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.read_table(TEST_SPLIT)
    values = table.column(column).to_pylist()
    values[row] = change(values[row])
    index = table.schema.get_field_index(column)
    table = table.set_column(
        index, table.schema.field(column), pa.array(values, table.schema.field(column).type)
    )
    out = tmp_path / "edited.parquet"
    pq.write_table(table, out)
    return out, table.column("episode_id")[row].as_py()


@pytest.mark.parametrize(
    ("column", "change", "needle"),
    [
        ("inspection_path_length", lambda v: -v, "is negative"),
        ("navigation_visible_length", lambda v: -1.0, "is negative"),
        ("visible_cell_count", lambda v: 0, "G is empty"),
        ("inspection_path_length", lambda v: v + 0.5, "m long"),
        ("inspection_path", lambda v: [[v[0][0] + 1.0, v[0][1]], *v[1:]], "does not begin at"),
        ("inspection_goal", lambda v: [v[0] + 0.3, v[1], v[2]], "does not end at inspection_goal"),
        ("target_position", lambda v: [v[0] + 1.0, v[1], v[2]], "moved without its ground truth"),
        ("geodesic_distance", lambda v: v + 0.2, "geodesic_ratio"),
    ],
)
def test_ground_truth_that_does_not_hold_together_is_refused_on_read(
    tmp_path, column, change, needle
):
    path, episode_id = _edited_split(tmp_path, column, change)
    result = CliRunner().invoke(main, ["stats", str(path)])
    line = one_line_error(result, str(path), episode_id, needle)
    assert column in line or needle == "G is empty"


def test_the_committed_splits_pass_the_ground_truth_checks():
    from sos_bench.episodes import read_episodes

    for split in sorted((ROOT / "datasets").glob("*/test.parquet")):
        episodes, _ = read_episodes(split)
        assert len(episodes) > 0


def test_every_committed_split_is_pinned_by_its_recipe():
    from sos_bench.datasets import dataset_names, load_recipe
    from sos_bench.episodes.io import file_sha256

    pinned = 0
    for name in dataset_names():
        recipe = load_recipe(name)
        for split_name in recipe.splits:
            split = recipe.split(split_name)
            if split.committed_path.exists():
                assert split.committed_sha256 == file_sha256(split.committed_path), split
                assert split.committed_file() == split.committed_path
                pinned += 1
            else:
                assert split.committed_sha256 is None, split
    committed = sorted((ROOT / "datasets").glob("*/*.parquet"))  # every file is some split's
    assert len(committed) >= 5 and pinned == len(committed), committed


def test_an_edited_committed_split_is_refused_as_the_dataset(tmp_path, monkeypatch, no_work):
    datasets = tmp_path / "datasets"
    shutil.copytree(ROOT / "datasets", datasets)
    edited = datasets / "sos-procedural-v1" / "test.parquet"
    data = bytearray(edited.read_bytes())
    data[-100] ^= 1  # one bit in the footer
    edited.write_bytes(bytes(data))
    monkeypatch.setenv("SOS_BENCH_DATASETS", str(datasets))
    result = CliRunner().invoke(
        main,
        [
            "evaluate",
            "--policy",
            "random",
            "--dataset",
            "sos-procedural-v1",
            "--split",
            "test",
            "--out",
            str(tmp_path / "r.json"),
        ],
    )
    one_line_error(result, str(edited), "recipe pins", "regenerate")


def test_an_oracle_edited_to_unprivileged_is_refused(tmp_path):
    oracle = tmp_path / "oracle.json"
    data = json.loads((COMMITTED_RESULTS / "oracle-inspection.json").read_text())
    assert data["privileged"] is True
    data["privileged"] = False
    oracle.write_text(json.dumps(data))
    result = CliRunner().invoke(
        main, ["leaderboard", str(COMMITTED_RESULTS / "random.json"), str(oracle)]
    )
    one_line_error(result, str(oracle), "privileged", "oracle-inspection", "edited")
    # and a built-in unprivileged policy cannot claim the privileged table's shelter either
    avoider = tmp_path / "avoider.json"
    data = json.loads((COMMITTED_RESULTS / "obstacle-avoider.json").read_text())
    data["privileged"] = True
    avoider.write_text(json.dumps(data))
    result = CliRunner().invoke(main, ["leaderboard", str(avoider)])
    one_line_error(result, str(avoider), "not privileged")


def test_evaluate_help_lists_every_alias():
    from sos_bench.policies import ALIASES

    result = CliRunner().invoke(main, ["evaluate", "--help"])
    text = " ".join(result.output.split())
    for alias in ALIASES:
        assert alias in text, alias


def test_a_learned_policy_with_other_weights_is_labelled_with_their_digest():
    from sos_bench.baselines.learned import WEIGHTS_DIR, SosPolicy
    from sos_bench.episodes.io import file_sha256

    shipped = SosPolicy()
    assert shipped.name == SosPolicy.name
    assert SosPolicy(weights=str(WEIGHTS_DIR / "sos.pt")).name == SosPolicy.name
    other = WEIGHTS_DIR / "sos-v1.pt"
    custom = SosPolicy(weights=str(other))
    assert custom.name == f"{SosPolicy.name} (custom weights {file_sha256(other)[:12]})"
    assert SosPolicy(weights=str(other), name="Mine").name == "Mine"


TURN_THEN_GO = """
import numpy as np

class TurnThenGo:
    depth_resolution = (64, 64)

    def reset(self, *, seed):
        self.rng = np.random.default_rng(seed)

    def act(self, obs):
        if abs(obs["target_angle"]) > 0.2:
            return np.array([1.0, 0.0, np.clip(obs["target_angle"] / (np.pi / 4), -1, 1)])
        return np.array([0.0, 1.0, 0.0])
"""


def test_the_readme_plugin_runs_unchanged_in_evaluate_and_on_the_env(two_episodes, tmp_path):
    """One observation contract: the README's TurnThenGo on evaluate's observation and, through
    PolicyView, on the Gymnasium environment's (whose Dict space keeps 1-element arrays)."""
    import gymnasium as gym

    from sos_bench.learn.envs import PolicyView
    from sos_bench.observation import array_form, harness_form

    plugin = tmp_path / "my_policy.py"
    plugin.write_text(TURN_THEN_GO)
    result = _evaluate_cli(two_episodes, tmp_path / "r.json", "--policy", f"{plugin}:TurnThenGo")
    assert result.exit_code == 0, result.output
    namespace: dict = {}
    exec(TURN_THEN_GO, namespace)
    policy = namespace["TurnThenGo"]()
    policy.reset(seed=0)
    raw = gym.make("sos/Inspection-v1", episodes=str(two_episodes), depth_resolution=(64, 64))
    obs, _ = raw.reset(seed=0)
    assert obs["target_angle"].shape == (1,) and obs["step"].shape == (1,)  # the learning form
    env = PolicyView(raw)
    obs, _ = env.reset(seed=0)
    assert type(obs["target_angle"]) is float and type(obs["step"]) is int
    for _ in range(3):
        obs, _reward, terminated, truncated, _info = env.step(policy.act(obs))
        if terminated or truncated:
            break
    back = harness_form(array_form(obs))  # the two forms convert into each other exactly
    assert back["step"] == obs["step"] and back["target_angle"] == obs["target_angle"]
    assert type(back["step"]) is int and np.array_equal(back["depth"], obs["depth"])


def test_gym_make_finds_the_environments_in_a_fresh_interpreter(two_episodes):
    import subprocess
    import sys

    code = (
        "import gymnasium as gym\n"
        f"env = gym.make('sos_bench:sos/Inspection-v1', episodes={str(two_episodes)!r})\n"
        "obs, info = env.reset(seed=0)\n"
        "print(sorted(obs))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "'target_angle'" in done.stdout
