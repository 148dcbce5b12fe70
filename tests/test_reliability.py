"""Fault injection: each case of the reliability issue (hostile or unlucky use) as a test.

docs/reliability.md lists what the tool guarantees and names the test here (or elsewhere) that
shows each guarantee.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from cli_checks import one_line_error
from click.testing import CliRunner
from results_copies import committed_results_copies
from toy_runs import FAILS_AT

from sos_bench.cli import main
from sos_bench.errors import SosBenchError

ROOT = Path(__file__).resolve().parents[1]
COMMITTED_RESULTS = ROOT / "leaderboards" / "sos-procedural-v1-test"
COMMITTED_TABLE = ROOT / "leaderboards" / "sos-procedural-v1-test.md"


def _copy_results(tmp_path, names=("random", "obstacle-avoider")):
    """Copies of two committed results files, cut to their first two scenes (the checks below
    refuse an edit whatever the number of rows; the committed table from the whole files:
    test_committed_table_is_recomputed_from_rows_byte_identical)."""
    return committed_results_copies(tmp_path, names)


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
    result = CliRunner().invoke(
        main, ["leaderboard", *map(str, paths), "--out", str(table), "--check"]
    )
    one_line_error(result, "random.json", "modes.ncns.sr.mean", "0.99")
    result = CliRunner().invoke(main, ["leaderboard", *map(str, paths)])  # rebuilding too
    one_line_error(result, "modes.ncns.sr.mean")


def test_edited_row_fails_naming_the_episode_and_field(tmp_path):
    paths = _copy_results(tmp_path)

    def flip(d):
        row = d["episodes"][5]
        row["success"] = True  # outcome stays "timeout"

    _edit(paths[0], flip)
    eid = json.loads(paths[0].read_text())["episodes"][5]["episode_id"]
    result = CliRunner().invoke(main, ["leaderboard", *map(str, paths)])
    one_line_error(result, eid, "success", "outcome")

    # a consistent edit of one row still changes the recomputed aggregates
    paths = _copy_results(tmp_path)

    def succeed(d):
        row = next(r for r in d["episodes"] if r["outcome"] == "timeout")
        row.update(success=True, outcome="success", spl=1.0)

    _edit(paths[0], succeed)
    result = CliRunner().invoke(main, ["leaderboard", *map(str, paths)])
    one_line_error(result, "modes.", "per-episode rows give")


def test_rows_removed_are_refused(tmp_path):
    paths = _copy_results(tmp_path)
    _edit(paths[0], lambda d: d.update(episodes=[]))
    result = CliRunner().invoke(main, ["leaderboard", *map(str, paths)])
    one_line_error(result, "no per-episode rows")


def test_different_max_steps_do_not_share_a_table(tmp_path):
    from sos_bench.leaderboard import leaderboard_of_files

    paths = _copy_results(tmp_path)
    _edit(paths[1], lambda d: d.update(max_steps=300))  # its rows (<= 100 steps) stay valid
    result = CliRunner().invoke(main, ["leaderboard", *map(str, paths)])
    one_line_error(result, "max_steps", "--separate-tables")
    text = leaderboard_of_files(paths, separate_tables=True)
    assert text.count("## Settings") == 2 and "max_steps 300" in text
    assert "Random" in text and "Obstacle" in text


def test_different_conditions_do_not_share_a_table(tmp_path):
    from sos_bench.leaderboard import leaderboard_of_files

    paths = _copy_results(tmp_path)
    conditions = {"visibility": "depth5x5", "depth_noise": "stereo", "actuation_noise": "none"}
    _edit(paths[1], lambda d: d.update(conditions=conditions))
    result = CliRunner().invoke(main, ["leaderboard", *map(str, paths)])
    one_line_error(result, "conditions", "--separate-tables")
    text = leaderboard_of_files(paths, separate_tables=True)
    assert text.count("## Settings") == 2
    assert "visibility depth5x5, depth noise stereo, actuation noise none" in text
    # spelling the defaults out is the same setting as leaving them out
    _edit(
        paths[1],
        lambda d: d.update(
            conditions={**conditions, "visibility": "geometric", "depth_noise": "none"}
        ),
    )
    assert "## Settings" not in leaderboard_of_files(paths)


def test_different_spec_or_schema_do_not_share_a_table(tmp_path):
    for change, needle in (
        (lambda d: d["spec"].update(agent_radius=0.2), "spec"),
        (lambda d: d.update(results_schema_version="2"), "results_schema_version"),
    ):
        paths = _copy_results(tmp_path)
        _edit(paths[1], change)
        result = CliRunner().invoke(main, ["leaderboard", *map(str, paths)])
        one_line_error(result, needle)


# ------------------------------------------------------------------------------------------
# shared fixtures: a small episode file (2 scenes x 2 episodes of the committed test split)


TEST_SPLIT = ROOT / "datasets" / "sos-procedural-v1" / "test.parquet"


@pytest.fixture(scope="module")
def small_episodes(tmp_path_factory):
    from sos_bench.episodes import read_episodes
    from sos_bench.episodes.io import write_episodes
    from sos_bench.episodes.schema import EpisodeSetMetadata

    episodes, meta = read_episodes(TEST_SPLIT)
    scenes = sorted({e.scene_id for e in episodes})[:2]
    keep = [e for s in scenes for e in [x for x in episodes if x.scene_id == s][:2]]
    path = tmp_path_factory.mktemp("small") / "small.parquet"
    write_episodes(
        path,
        keep,
        EpisodeSetMetadata(
            spec=meta.spec, generator=meta.generator, scenes={s: meta.scenes[s] for s in scenes}
        ),
    )
    return path


def _plugin(tmp_path, body, name="plugin.py"):
    import textwrap

    path = tmp_path / name
    path.write_text(textwrap.dedent(body))
    return str(path)


def _evaluate(policy, episodes, out, **options):
    from sos_bench.evaluate import EvaluationRequest, evaluate

    request = EvaluationRequest(
        policy=policy,
        policy_args=options.pop("args", {}),
        episodes=episodes,
        modes=options.pop("modes", ("cs", "ncns")),
        max_steps=options.pop("max_steps", 30),
        **options,
    )
    return evaluate(request, out, workers=1, progress=False)


# ------------------------------------------------------------------------------------------
# 3. nothing a privileged plugin does to what it is given reaches the simulator

VANDAL = """
import numpy as np

def vandalise(obs, vandal):
    if not vandal:
        return
    info = obs["privileged"]
    grid, episode = info.grid, info.episode
    for name in ("free", "occupied", "floor"):
        array = getattr(grid, name)
        array.setflags(write=True)
        array[...] = name != "occupied"
    grid.origin.setflags(write=True)
    grid.origin[:] += 1.0
    for name in ("start_position", "target_position", "inspection_goal", "inspection_path"):
        array = getattr(episode, name)
        array.setflags(write=True)
        array[...] = 0.0
    object.__setattr__(episode, "inspection_path_length", 1e-3)
    object.__setattr__(grid, "resolution", 1.0)
    for key in ("depth", "target_vector", "prev_actions", "pose"):
        array = obs[key] if key != "pose" else info.pose
        array[...] = 0.0

def action(step):
    return [0.0, 1.0, 0.0] if step % 9 else [1.0, 0.0, 0.6]

class P:
    privileged = True
    def __init__(self, vandal=False):
        self.vandal = vandal
    def reset(self, *, seed):
        self.t = 0
    def act(self, obs):
        vandalise(obs, self.vandal)
        self.t += 1
        return action(self.t)

class B(P):
    batch_size = 3
    def reset(self, *, seed, slot=0):
        self.t = getattr(self, "t", {})
        self.t[slot] = 0
    def act_batch(self, obs_list, slots):
        out = []
        for obs, slot in zip(obs_list, slots):
            vandalise(obs, self.vandal)
            self.t[slot] += 1
            out.append(action(self.t[slot]))
        return out
"""


@pytest.mark.parametrize("cls", ["P", "B"])  # per-episode act() and batched act_batch()
def test_a_privileged_plugin_cannot_change_the_simulator(small_episodes, tmp_path, cls):
    plugin = _plugin(tmp_path, VANDAL)
    clean = _evaluate(f"{plugin}:{cls}", small_episodes, tmp_path / "clean.json")
    vandal = _evaluate(
        f"{plugin}:{cls}", small_episodes, tmp_path / "vandal.json", args={"vandal": True}
    )
    assert clean["episodes"] == vandal["episodes"]
    assert sum(row["collisions"] for row in clean["episodes"]) > 0  # the walls mattered


# ------------------------------------------------------------------------------------------
# 5 and 9. a default timeout on every policy call, validated options, sys.exit in a plugin

SLOW = """
import sys
import time

class Forever:
    def reset(self, *, seed): pass
    def act(self, obs):
        while True:
            time.sleep(0.01)

class ResetForever(Forever):
    def reset(self, *, seed):
        while True:
            time.sleep(0.01)

class BatchForever:
    batch_size = 2
    def reset(self, *, seed, slot=0): pass
    def act(self, obs): return [1, 0, 1]
    def act_batch(self, obs_list, slots):
        while True:
            time.sleep(0.01)

class BatchResetForever(BatchForever):
    def reset(self, *, seed, slot=0):
        while True:
            time.sleep(0.01)

class SlowOnce:
    def reset(self, *, seed): self.slept = False
    def act(self, obs):
        if not self.slept:
            time.sleep(0.4)
            self.slept = True
        return [1, 0, 1]

class RecordsTheAlarm(SlowOnce):
    # appends the seconds left on the step alarm (SIGALRM's timer; 0: none set) at each act()
    def act(self, obs):
        import os, signal
        with open(os.environ["SOS_TEST_ALARM_LOG"], "a") as log:
            log.write(f"{signal.getitimer(signal.ITIMER_REAL)[0]}\\n")
        return super().act(obs)

class Exits:
    def reset(self, *, seed): pass
    def act(self, obs): sys.exit(3)

class ExitsInBatch(BatchForever):
    def act_batch(self, obs_list, slots): sys.exit(4)
"""


def test_the_default_step_timeout_is_60_seconds():
    from sos_bench.evaluate import DEFAULT_STEP_TIMEOUT, EvaluationRequest

    assert DEFAULT_STEP_TIMEOUT == 60.0
    request = EvaluationRequest(policy="random", policy_args={}, episodes=TEST_SPLIT, modes=("cs",))
    assert request.step_timeout == DEFAULT_STEP_TIMEOUT
    help_text = CliRunner().invoke(main, ["evaluate", "--help"]).output
    assert f"default: {DEFAULT_STEP_TIMEOUT:g}" in help_text
    with pytest.raises(ValueError, match="step_timeout"):
        EvaluationRequest(
            policy="random", policy_args={}, episodes=TEST_SPLIT, modes=("cs",), step_timeout=-1
        )


def test_the_cli_passes_the_default_timeout(small_episodes, tmp_path, monkeypatch):
    import sos_bench.evaluate as evaluation

    seen = {}

    def fake(request, out, **options):
        seen["timeout"] = request.step_timeout
        raise SosBenchError("stop here")

    monkeypatch.setattr(evaluation, "evaluate", fake)
    args = [
        "evaluate",
        "--policy",
        "random",
        "--episodes",
        str(small_episodes),
        "--out",
        str(tmp_path / "r.json"),
    ]
    CliRunner().invoke(main, args)
    assert seen["timeout"] == 60.0
    CliRunner().invoke(main, [*args, "--step-timeout", "0"])
    assert seen["timeout"] == 0.0


def test_a_negative_step_timeout_is_an_option_error(small_episodes, tmp_path):
    result = CliRunner().invoke(
        main,
        [
            "evaluate",
            "--policy",
            "random",
            "--episodes",
            str(small_episodes),
            "--step-timeout",
            "-1",
            "--out",
            str(tmp_path / "r.json"),
        ],
    )
    assert result.exit_code == 2
    assert "Invalid value for '--step-timeout'" in result.output
    assert "policy" not in result.output.lower().split("--step-timeout")[-1]


@pytest.mark.parametrize(
    "cls, call",
    [
        ("Forever", "act()"),
        ("ResetForever", "reset()"),
        ("BatchForever", "act_batch()"),
        ("BatchResetForever", "reset()"),
    ],
)
def test_a_policy_call_that_never_returns_is_stopped(small_episodes, tmp_path, cls, call):
    from sos_bench.errors import PolicyError

    plugin = _plugin(tmp_path, SLOW)
    with pytest.raises(
        PolicyError,
        match=rf"{call.replace('(', '.').replace(')', '.')} did "
        r"not return within 0.3 s",
    ):
        _evaluate(
            f"{plugin}:{cls}", small_episodes, tmp_path / "r.json", step_timeout=0.3, modes=("cs",)
        )


def test_step_timeout_zero_means_no_limit(small_episodes, tmp_path, monkeypatch):
    """With 0 no alarm runs during act() (a 0.4 s call passes); with the default one does, set
    to 60 s: the two are told apart by the timer the policy sees, not by waiting a minute."""
    plugin = _plugin(tmp_path, SLOW)
    left = {}
    for name, options in (("zero", {"step_timeout": 0}), ("default", {})):
        log = tmp_path / f"{name}.log"
        monkeypatch.setenv("SOS_TEST_ALARM_LOG", str(log))
        results = _evaluate(
            f"{plugin}:RecordsTheAlarm",
            small_episodes,
            tmp_path / f"{name}.json",
            modes=("cs",),
            max_steps=3,
            max_episodes_per_scene=1,
            **options,
        )
        assert len(results["episodes"]) == 2
        left[name] = [float(v) for v in log.read_text().split()]
    assert left["zero"] and set(left["zero"]) == {0.0}
    assert left["default"] and all(59.0 < v <= 60.0 for v in left["default"])


@pytest.mark.parametrize("cls, code", [("Exits", "3"), ("ExitsInBatch", "4")])
def test_sys_exit_in_a_plugin_is_aone_line_error(small_episodes, tmp_path, cls, code):
    plugin = _plugin(tmp_path, SLOW)
    result = CliRunner().invoke(
        main,
        [
            "evaluate",
            "--policy",
            f"{plugin}:{cls}",
            "--episodes",
            str(small_episodes),
            "--mode",
            "cs",
            "--workers",
            "1",
            "--quiet",
            "--out",
            str(tmp_path / "r.json"),
        ],
    )
    one_line_error(result, f"sys.exit({code})", cls)


def _rewrite_episodes(src, dst, change_episode=None, change_meta=None):
    """A copy of an episode file with ``change_episode(i, episode) -> episode`` applied."""
    from sos_bench.episodes import read_episodes
    from sos_bench.episodes.io import write_episodes

    episodes, meta = read_episodes(src)
    if change_episode is not None:
        episodes = [change_episode(i, e) for i, e in enumerate(episodes)]
    if change_meta is not None:
        meta = change_meta(meta)
    write_episodes(dst, episodes, meta)
    return dst


def test_stats_json_is_strict_json(small_episodes, tmp_path):
    import dataclasses

    path = _rewrite_episodes(
        small_episodes,
        tmp_path / "zero.parquet",
        lambda i, e: dataclasses.replace(e, navigation_visible_length=0.0),
    )
    result = CliRunner().invoke(main, ["stats", str(path), "--json"])
    assert result.exit_code == 0, result.output

    def refuse(constant):
        raise AssertionError(f"{constant} is not JSON")

    data = json.loads(result.output, parse_constant=refuse)
    assert data["inspection_to_navigation_visible_ratio"] is None
    text = CliRunner().invoke(main, ["stats", str(path)]).output
    assert "inspection / navigation       n/a" in text


# ------------------------------------------------------------------------------------------
# 4. scene sources resolve only inside the scene roots, refused before anything is opened


def _write_map(folder, name="room", image_name=None, image_value=None):
    import numpy as np
    from PIL import Image

    folder.mkdir(parents=True, exist_ok=True)
    pixels = np.full((40, 40), 254, np.uint8)
    pixels[0, :] = pixels[-1, :] = pixels[:, 0] = pixels[:, -1] = 0
    image = folder / (image_name or f"{name}.pgm")
    Image.fromarray(pixels).save(image)
    yaml = folder / f"{name}.yaml"
    yaml.write_text(
        f"image: {image_value or image.name}\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\n"
    )
    return yaml


@pytest.fixture()
def opened(monkeypatch):
    """Every path opened through open / io.open / os.open while the test runs."""
    import builtins
    import io
    import os

    seen = []
    real_open, real_os_open = builtins.open, os.open

    def spy_open(file, *args, **kwargs):
        if isinstance(file, (str, bytes, os.PathLike)):
            seen.append(os.path.realpath(file))
        return real_open(file, *args, **kwargs)

    def spy_os_open(path, *args, **kwargs):
        seen.append(os.path.realpath(path))
        return real_os_open(path, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", spy_open)
    monkeypatch.setattr(io, "open", spy_open)
    monkeypatch.setattr(os, "open", spy_os_open)
    return seen


def _meta_with(scene_id, source, sha):
    from sos_bench.episodes.schema import EpisodeSetMetadata
    from sos_bench.spec import DEFAULT_SPEC

    return EpisodeSetMetadata(
        spec=DEFAULT_SPEC, scenes={scene_id: {"source": str(source), "sha256": sha}}
    )


def test_a_scene_source_outside_the_roots_is_refused_before_it_is_opened(
    tmp_path, opened, monkeypatch
):
    from sos_bench.episodes.resolve import load_episode_scene
    from sos_bench.errors import SceneError
    from sos_bench.scenes import load_scene

    monkeypatch.delenv("SOS_BENCH_SCENES_DIR", raising=False)
    outside = _write_map(tmp_path / "elsewhere")
    sha = load_scene(outside).sha256
    episodes = tmp_path / "data" / "episodes.parquet"
    opened.clear()
    with pytest.raises(SceneError, match="outside the scene roots"):
        load_episode_scene(_meta_with("room", outside, sha), "room", episodes_path=episodes)
    assert not [p for p in opened if "elsewhere" in p]
    # the same file is found once its folder is a root: --scenes-dir, or $SOS_BENCH_SCENES_DIR
    scene = load_episode_scene(
        _meta_with("room", outside, sha),
        "room",
        episodes_path=episodes,
        scenes_dir=tmp_path / "elsewhere",
    )
    assert scene.scene_id == "room"
    monkeypatch.setenv("SOS_BENCH_SCENES_DIR", str(tmp_path / "elsewhere"))
    assert (
        load_episode_scene(
            _meta_with("room", outside, sha), "room", episodes_path=episodes
        ).scene_id
        == "room"
    )
    # beside the episode file is inside too; a symbolic link out of the roots is not
    monkeypatch.delenv("SOS_BENCH_SCENES_DIR")
    beside = _write_map(tmp_path / "data")
    assert (
        load_episode_scene(
            _meta_with("room", beside, load_scene(beside).sha256), "room", episodes_path=episodes
        ).scene_id
        == "room"
    )
    (tmp_path / "data" / "link.yaml").symlink_to(outside)
    opened.clear()
    with pytest.raises(SceneError, match="outside the scene roots"):
        load_episode_scene(
            _meta_with("link", tmp_path / "data" / "link.yaml", sha), "link", episodes_path=episodes
        )
    assert not [p for p in opened if "elsewhere" in p]


def test_evaluate_refuses_an_absolute_source_outside_the_roots(
    small_episodes, tmp_path, opened, monkeypatch
):
    import dataclasses

    monkeypatch.delenv("SOS_BENCH_SCENES_DIR", raising=False)
    secret = tmp_path / "secret" / "shadow.yaml"
    secret.parent.mkdir()
    secret.write_text("image: shadow.pgm\n")

    def point_outside(meta):
        scenes = {
            sid: {"source": str(secret), "sha256": e["sha256"]} for sid, e in meta.scenes.items()
        }
        return dataclasses.replace(meta, scenes=scenes)

    (tmp_path / "data").mkdir()
    path = _rewrite_episodes(
        small_episodes, tmp_path / "data" / "e.parquet", change_meta=point_outside
    )
    opened.clear()
    result = CliRunner().invoke(
        main,
        [
            "evaluate",
            "--policy",
            "random",
            "--episodes",
            str(path),
            "--mode",
            "cs",
            "--workers",
            "1",
            "--quiet",
            "--out",
            str(tmp_path / "r.json"),
        ],
    )
    one_line_error(result, "shadow.yaml", "outside the scene roots")
    assert str(secret) not in opened


def test_a_ros_map_image_outside_its_folder_is_refused_before_it_is_opened(tmp_path, opened):
    secret = tmp_path / "secret.pgm"
    secret.write_bytes(b"P5\n1 1\n255\n\x00")
    for value in (str(secret), "../secret.pgm"):
        yaml = _write_map(tmp_path / "maps", image_value=value)
        opened.clear()
        result = CliRunner().invoke(main, ["scenes", "info", str(yaml)])
        one_line_error(result, "outside the YAML's folder")
        assert str(secret) not in opened
    (tmp_path / "maps3" / "img").mkdir(parents=True)
    yaml = _write_map(tmp_path / "maps3", image_name="img/room.pgm", image_value="img/room.pgm")
    assert CliRunner().invoke(main, ["scenes", "info", str(yaml)]).exit_code == 0


def test_a_scene_id_that_does_not_match_its_scene_is_named(tmp_path):
    from sos_bench.episodes.resolve import load_episode_scene
    from sos_bench.errors import SchemaError
    from sos_bench.scenes import load_scene

    yaml = _write_map(tmp_path)
    with pytest.raises(SchemaError, match=r"e.parquet: scene_id 'kitchen'.*scene 'room'"):
        load_episode_scene(
            _meta_with("kitchen", yaml, load_scene(yaml).sha256),
            "kitchen",
            episodes_path=tmp_path / "e.parquet",
        )


# ------------------------------------------------------------------------------------------
# 6. episode files validated on read (finite values) and against their scene (on the grid)


@pytest.mark.parametrize(
    "field, value",
    [
        ("start_yaw", float("nan")),
        ("geodesic_distance", float("inf")),
        ("start_position", [0.0, float("nan"), 0.0]),
        ("inspection_path", [[0.0, 0.0], [1.0, float("-inf")]]),
    ],
)
def test_non_finite_values_are_refused_on_read(small_episodes, tmp_path, field, value):
    import dataclasses

    path = _rewrite_episodes(
        small_episodes,
        tmp_path / "bad.parquet",
        lambda i, e: dataclasses.replace(e, **{field: value}) if i == 2 else e,
    )
    from sos_bench.episodes import read_episodes

    eid = read_episodes(small_episodes)[0][2].episode_id
    result = CliRunner().invoke(main, ["stats", str(path)])
    one_line_error(result, "bad.parquet", eid, field, "non-finite")


@pytest.mark.parametrize(
    "field, value",
    [("start_position", [500.0, 500.0, 0.0]), ("target_position", [-400.0, 3.0, 1.0])],
)
def test_positions_off_the_grid_are_named(small_episodes, tmp_path, field, value):
    import dataclasses

    path = _rewrite_episodes(
        small_episodes,
        tmp_path / "off.parquet",
        lambda i, e: dataclasses.replace(e, **{field: value}) if i == 1 else e,
    )
    from sos_bench.episodes import read_episodes

    eid = read_episodes(small_episodes)[0][1].episode_id
    result = CliRunner().invoke(
        main,
        [
            "evaluate",
            "--policy",
            "random",
            "--episodes",
            str(path),
            "--mode",
            "cs",
            "--workers",
            "1",
            "--quiet",
            "--out",
            str(tmp_path / "r.json"),
        ],
    )
    one_line_error(result, "off.parquet", eid, field)


# ------------------------------------------------------------------------------------------
# 6. output paths checked before any work; a full disk at the final write is one line


def _bad_outputs(tmp_path, monkeypatch):
    folder = tmp_path / "a-folder.json"
    folder.mkdir()
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    read_only = tmp_path / "read-only"
    read_only.mkdir()
    import os

    real_access = os.access
    monkeypatch.setattr(
        os,
        "access",
        lambda p, mode, **kw: False if Path(p) == read_only else real_access(p, mode, **kw),
    )
    return [
        (folder, "is a folder"),
        (a_file / "r.json", "is a file, not a folder"),
        (read_only / "r.json", "not writable"),
    ]


def test_evaluate_checks_its_output_before_any_work(small_episodes, tmp_path, monkeypatch, no_work):
    from sos_bench.errors import OutputError

    for out, reason in _bad_outputs(tmp_path, monkeypatch):
        result = CliRunner().invoke(
            main,
            [
                "evaluate",
                "--policy",
                "random",
                "--episodes",
                str(small_episodes),
                "--workers",
                "1",
                "--quiet",
                "--out",
                str(out),
            ],
        )
        if out.is_dir():  # click's own check of --out: an option error, exit 2
            assert result.exit_code == 2 and "is a directory" in result.output
        else:
            one_line_error(result, str(out), reason)
        with pytest.raises(OutputError, match=reason):
            _evaluate("random", small_episodes, out)


def test_generate_checks_its_output_before_any_work(tmp_path, monkeypatch, no_work):
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    cases = [
        (out.with_suffix(".parquet") if out.suffix == ".json" else out, reason)
        for out, reason in _bad_outputs(tmp_path, monkeypatch)
    ]
    (tmp_path / "a-folder.parquet").mkdir()
    cases += [(a_file, "exists and is a file")]
    for out, reason in cases:
        result = CliRunner().invoke(
            main,
            [
                "generate",
                "--scene",
                "procedural:3",
                "--episodes-per-scene",
                "1",
                "--workers",
                "1",
                "--quiet",
                "--out",
                str(out),
            ],
        )
        one_line_error(result, str(out), reason)


def test_a_full_disk_at_the_final_write_is_one_line_and_resumable(
    small_episodes, tmp_path, monkeypatch
):
    import errno
    import os

    out = tmp_path / "r.json"
    real_replace = os.replace

    def full(src, dst, **kwargs):
        if Path(dst) == out:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_replace(src, dst, **kwargs)

    args = [
        "evaluate",
        "--policy",
        "random",
        "--episodes",
        str(small_episodes),
        "--mode",
        "cs",
        "--workers",
        "1",
        "--quiet",
        "--out",
        str(out),
    ]
    monkeypatch.setattr(os, "replace", full)
    result = CliRunner().invoke(main, args)
    one_line_error(result, str(out), "No space left on device")
    assert not out.exists() and not list(tmp_path.glob(".r.json.*.tmp"))
    assert len(list((tmp_path / "r.json.parts").glob("cs-*.json"))) == 4  # rows kept
    monkeypatch.setattr(os, "replace", real_replace)
    assert CliRunner().invoke(main, args).exit_code == 0 and out.exists()


# ------------------------------------------------------------------------------------------
# 6. a grid over the cell limit is refused before anything is allocated


def test_a_huge_grid_is_refused_before_allocation_with_a_hint(tmp_path, monkeypatch):
    import yaml as yaml_lib

    import sos_bench.grid as grid_module

    def forbidden(*args, **kwargs):
        raise AssertionError("the grid was allocated")

    monkeypatch.setattr(grid_module, "_rasterise_slab", forbidden)
    monkeypatch.delenv("SOS_BENCH_MAX_CELLS", raising=False)
    path = _write_map(tmp_path)
    data = yaml_lib.safe_load(path.read_text())
    data["resolution"] = 50.0  # 40 px x 50 m: 2 km, 40000 x 40000 cells at 5 cm
    path.write_text(yaml_lib.safe_dump(data))
    result = CliRunner().invoke(main, ["scenes", "info", str(path)])
    one_line_error(result, "room.yaml", "1,600,", "--max-cells")


def test_max_cells_lowers_and_raises_the_limit(tmp_path, monkeypatch):
    from sos_bench.grid import DEFAULT_MAX_CELLS, MAX_CELLS_ENV, max_grid_cells

    monkeypatch.delenv(MAX_CELLS_ENV, raising=False)
    assert max_grid_cells() == DEFAULT_MAX_CELLS
    help_text = CliRunner().invoke(main, ["scenes", "info", "--help"]).output
    assert f"{DEFAULT_MAX_CELLS}" in help_text
    path = _write_map(tmp_path)  # 4 m x 4 m: about 6400 cells
    monkeypatch.setenv(MAX_CELLS_ENV, str(DEFAULT_MAX_CELLS))  # the option sets it; restored
    result = CliRunner().invoke(main, ["scenes", "info", str(path), "--max-cells", "1000"])
    one_line_error(result, "more than the limit of 1,000", "--max-cells")
    result = CliRunner().invoke(main, ["scenes", "info", str(path), "--max-cells", "100000"])
    assert result.exit_code == 0, result.output
    result = CliRunner().invoke(main, ["scenes", "info", str(path), "--max-cells", "0"])
    assert result.exit_code == 2 and "Invalid value for '--max-cells'" in result.output
    assert "--max-cells" in CliRunner().invoke(main, ["evaluate", "--help"]).output
    assert "--max-cells" in CliRunner().invoke(main, ["generate", "--help"]).output


# ------------------------------------------------------------------------------------------
# 8. workers die with their driver (kill -9 of the driver)


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return False
    return state not in ("Z", "X")  # a zombie waiting for its reaper has stopped


def test_kill_9_of_the_driver_ends_its_workers(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    (tmp_path / "sleeper.py").write_text(
        "import os, time\n"
        "def work(folder, k):\n"
        "    open(os.path.join(folder, f'{k}.pid'), 'w').write(str(os.getpid()))\n"
        "    time.sleep(300)\n"
    )
    driver = (
        "import sys\n"
        "import sleeper\n"
        "from sos_bench.executors import LocalExecutor\n"
        f"list(LocalExecutor(2).map_unordered(sleeper.work, [({str(tmp_path)!r}, 0), "
        f"({str(tmp_path)!r}, 1)]))\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT)]))
    process = subprocess.Popen([sys.executable, "-c", driver], env=env)
    try:
        deadline = time.monotonic() + 120
        while len(list(tmp_path.glob("*.pid"))) < 2:
            assert time.monotonic() < deadline and process.poll() is None, "workers never ran"
            time.sleep(0.2)
        pids = [int(p.read_text()) for p in tmp_path.glob("*.pid")]
        assert all(_alive(pid) for pid in pids)
        process.send_signal(signal.SIGKILL)
        process.wait()
        deadline = time.monotonic() + 10
        while any(_alive(pid) for pid in pids) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(pid) for pid in pids)
    finally:
        if process.poll() is None:
            process.kill()
        for p in tmp_path.glob("*.pid"):
            pid = int(p.read_text())
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def test_the_fallback_watch_thread_ends_a_worker_whose_driver_died(tmp_path):
    """Where prctl is not available: the watch thread of die_with_driver."""
    import subprocess
    import sys

    script = (
        "import ctypes, os, time\n"
        "from sos_bench import executors\n"
        "def no_libc(*args, **kwargs):\n"
        "    raise OSError('no libc here')\n"
        "ctypes.CDLL = no_libc\n"  # no prctl: the watch thread must do it
        "executors.die_with_driver(os.getppid() + 10**7)\n"  # a driver that is already gone
        "time.sleep(30)\n"
        "raise SystemExit(0)\n"
    )
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    result = subprocess.run(
        [sys.executable, "-c", script],
        env=env,
        timeout=20,
        check=False,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 1 and not result.stderr, result.stderr


# ------------------------------------------------------------------------------------------
# 1 and 7 (fixed before this module): the cases, reproduced


def test_two_generate_runs_on_one_output_do_not_mix(tmp_path):
    """Issue case 1: a second run on the same --out exits 2 at once naming the first; the
    first writes its own rows (the same bytes as a run alone)."""
    import os
    import subprocess
    import sys
    import time

    out = tmp_path / "x.parquet"
    first = [
        "--scene",
        "procedural:3",
        "--scene",
        "procedural:4",
        "--episodes-per-scene",
        "4",
        "--seed",
        "0",
        "--workers",
        "1",
        "--quiet",
    ]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    process = subprocess.Popen(
        [sys.executable, "-m", "sos_bench.cli", "generate", *first, "--out", str(out)], env=env
    )
    lock = tmp_path / "x.parquet.lock"
    deadline = time.monotonic() + 60
    while not lock.exists():
        assert time.monotonic() < deadline and process.poll() is None, "no lock was taken"
        time.sleep(0.02)
    second = CliRunner().invoke(
        main,
        [
            "generate",
            "--scene",
            "procedural:3",
            "--scene",
            "procedural:12",
            "--episodes-per-scene",
            "4",
            "--seed",
            "1",
            "--workers",
            "1",
            "--quiet",
            "--out",
            str(out),
        ],
    )
    assert process.wait(timeout=300) == 0
    one_line_error(second, "being written by another run", f"pid {process.pid}")
    alone = tmp_path / "alone.parquet"
    assert CliRunner().invoke(main, ["generate", *first, "--out", str(alone)]).exit_code == 0
    assert out.read_bytes() == alone.read_bytes()


def test_a_rerun_adding_trajectories_does_not_reuse_rows_without_them(
    small_episodes, tmp_path, monkeypatch
):
    """Issue case 7: the rows of a run without --trajectories are not reused by one with it."""
    import shutil

    from sos_bench.results import Results

    plugin = _plugin(tmp_path, FAILS_AT)
    out = tmp_path / "r.json"
    args = [
        "evaluate",
        "--policy",
        f"{plugin}:P",
        "--episodes",
        str(small_episodes),
        "--mode",
        "cs",
        "--workers",
        "1",
        "--quiet",
        "--max-steps",
        "5",
        "--out",
        str(out),
    ]
    monkeypatch.setenv("SOS_TEST_FAIL_AT", "2")  # each scene's policy: its second episode
    result = CliRunner().invoke(main, args)
    one_line_error(result, "interrupted")
    parts = tmp_path / "r.json.parts"
    assert len(list(parts.glob("cs-*.json"))) == 1
    monkeypatch.delenv("SOS_TEST_FAIL_AT")
    result = CliRunner().invoke(main, [*args, "--trajectories"])
    one_line_error(result, "different run")
    shutil.rmtree(parts)
    assert CliRunner().invoke(main, [*args, "--trajectories"]).exit_code == 0
    results = Results.load(out)
    assert len(results.trajectories()) == len(results.rows) == 4


def test_habitat_export_does_not_read_a_scene_outside_the_roots(
    small_episodes, tmp_path, opened, monkeypatch
):
    import dataclasses

    from sos_bench.errors import SceneError
    from sos_bench.interop.habitat import export_habitat

    monkeypatch.delenv("SOS_BENCH_SCENES_DIR", raising=False)
    secret = tmp_path / "secret" / "house.glb"
    secret.parent.mkdir()
    secret.write_bytes(b"glTF not really")

    def point_outside(meta):
        return dataclasses.replace(
            meta, scenes={sid: {"source": str(secret), "sha256": "0" * 64} for sid in meta.scenes}
        )

    (tmp_path / "data").mkdir()
    path = _rewrite_episodes(
        small_episodes, tmp_path / "data" / "e.parquet", change_meta=point_outside
    )
    opened.clear()
    with pytest.raises(SceneError, match="outside the scene roots"):
        export_habitat(path, tmp_path / "out")
    assert str(secret) not in opened
