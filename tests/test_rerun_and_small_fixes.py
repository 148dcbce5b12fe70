"""Issue 28: friction in the fix-and-rerun loop (a parts folder that holds no finished part does
not block the next run; one that does says how to resume or `--restart`), the scene-roots
warning of `generate`, and the small ones on mesh scenes (the cell limit before any
rasterisation, the hint for inverted normals, the progress bar, the docs' example)."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest
from cli_checks import one_line_error
from click.testing import CliRunner
from toy_runs import FAILS_AT, toy_run

from sos_bench.cli import main
from sos_bench.errors import SosBenchError

ROOT = Path(__file__).resolve().parents[1]


# --- run_resumable: a folder without finished parts is taken over -------------------------------


def dies_at(stop):
    def compute(numbers, emit):
        for n in numbers:
            if n == stop:
                raise RuntimeError("crashed")
            emit(f"{n:03d}.txt", str(n * n).encode())

    return compute


def _dies_at_0(numbers, emit):
    return dies_at(0)(numbers, emit)


def _dies_at_3(numbers, emit):
    return dies_at(3)(numbers, emit)


def test_a_run_that_finished_nothing_does_not_block_a_run_of_other_arguments(tmp_path):
    out = tmp_path / "out.txt"
    with pytest.raises(RuntimeError, match="crashed"):
        toy_run(out, "first", compute=_dies_at_0)
    parts = tmp_path / "out.txt.parts"
    assert sorted(p.name for p in parts.iterdir()) == ["run.json"]
    (parts / ".000.txt.abc.tmp").write_text("half")  # a write that never finished is no part
    assert toy_run(out, "second") == (55, [0, 1, 2, 3, 4, 5])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_finished_parts_of_another_run_are_refused_saying_how_many_and_what_to_do(tmp_path):
    out = tmp_path / "out.txt"
    with pytest.raises(RuntimeError, match="crashed"):
        toy_run(out, "first", compute=_dies_at_3)
    with pytest.raises(SosBenchError) as err:
        toy_run(out, "second")
    message = str(err.value)
    assert "\n" not in message
    assert "holds 3 finished part(s) of a different run" in message
    assert "resume" in message and "--restart" in message
    parts = tmp_path / "out.txt.parts"
    assert len(list(parts.glob("*.txt"))) == 3  # the refusal keeps them
    # resuming the first run still works: its 3 parts are reused
    assert toy_run(out, "first") == (55, [3, 4, 5])


def test_restart_discards_the_parts_of_another_run_and_of_the_same_run(tmp_path):
    out = tmp_path / "out.txt"
    with pytest.raises(RuntimeError):
        toy_run(out, "first", compute=_dies_at_3)
    assert toy_run(out, "second", restart=True) == (55, [0, 1, 2, 3, 4, 5])
    with pytest.raises(RuntimeError):
        toy_run(out, "first", compute=_dies_at_3)
    assert toy_run(out, "first", restart=True) == (55, [0, 1, 2, 3, 4, 5])  # no reuse
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


# --- the CLI: evaluate and generate ---------------------------------------------------------------


def _write_map(folder: Path, name: str = "room") -> Path:
    """A 6 x 6 m ROS map with a wall in the middle: two episodes sample in about a second."""
    from PIL import Image

    folder.mkdir(parents=True, exist_ok=True)
    pixels = np.full((60, 60), 254, np.uint8)
    pixels[0, :] = pixels[-1, :] = pixels[:, 0] = pixels[:, -1] = 0
    pixels[10:50, 30] = 0
    Image.fromarray(pixels).save(folder / f"{name}.pgm")
    yaml = folder / f"{name}.yaml"
    yaml.write_text(f"image: {name}.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\n")
    return yaml


GENERATE = ["--episodes-per-scene", "2", "--min-distance", "0.5", "--max-distance", "5"]
QUIET = ["--workers", "1", "--quiet"]


@pytest.fixture(scope="module")
def map_episodes(tmp_path_factory):
    """Two episodes of a small ROS map lying beside their episode file (inside the roots)."""
    folder = tmp_path_factory.mktemp("data")
    scene = _write_map(folder)
    out = folder / "e.parquet"
    result = CliRunner().invoke(
        main,
        ["generate", "--scene", str(scene), *GENERATE, *QUIET, "--out", str(out)],
    )
    assert result.exit_code == 0, result.output
    return out


def _evaluate_args(policy, episodes, out):
    options = ["--mode", "cs", *QUIET, "--max-steps", "5", "--out", str(out)]
    return ["evaluate", "--policy", policy, "--episodes", str(episodes), *options]


def test_evaluate_rerun_after_a_failure_before_any_episode_is_not_refused(
    map_episodes, tmp_path, monkeypatch
):
    plugin = tmp_path / "plugin.py"
    plugin.write_text(textwrap.dedent(FAILS_AT))
    out = tmp_path / "r.json"
    monkeypatch.setenv("SOS_TEST_FAIL_AT", "1")  # the first episode's reset
    one_line_error(CliRunner().invoke(main, _evaluate_args(f"{plugin}:P", map_episodes, out)))
    assert sorted(p.name for p in (tmp_path / "r.json.parts").iterdir()) == ["run.json"]
    # the fixed rerun (here: another policy, another key) runs
    result = CliRunner().invoke(main, _evaluate_args("random", map_episodes, out))
    assert result.exit_code == 0, result.output
    assert len(json.loads(out.read_text())["episodes"]) == 2
    assert not (tmp_path / "r.json.parts").exists()


def test_evaluate_names_the_finished_rows_of_another_run_and_restart_discards_them(
    map_episodes, tmp_path, monkeypatch
):
    plugin = tmp_path / "plugin.py"
    plugin.write_text(textwrap.dedent(FAILS_AT))
    out = tmp_path / "r.json"
    monkeypatch.setenv("SOS_TEST_FAIL_AT", "2")  # after one finished row
    one_line_error(CliRunner().invoke(main, _evaluate_args(f"{plugin}:P", map_episodes, out)))
    assert len(list((tmp_path / "r.json.parts").glob("cs-*.json"))) == 1
    args = _evaluate_args("random", map_episodes, out)
    one_line_error(
        CliRunner().invoke(main, args), "1 finished part(s) of a different run", "--restart"
    )
    result = CliRunner().invoke(main, [*args, "--restart"])
    assert result.exit_code == 0, result.output
    rows = json.loads(out.read_text())["episodes"]
    assert len(rows) == 2 and json.loads(out.read_text())["policy"]["name"] == "Random"
    assert not (tmp_path / "r.json.parts").exists()


def test_generate_restart_discards_the_scenes_of_another_run(tmp_path, monkeypatch):
    from sos_bench.episodes import generate as generate_mod

    def args(out="e.parquet", *more):
        scenes = ["--scene", "procedural:3", "--scene", "procedural:11"]
        options = ["--episodes-per-scene", "2", *QUIET, "--out", str(tmp_path / out)]
        return ["generate", *scenes, *more, *options]

    real = generate_mod.scene_part_bytes

    def second_scene_fails(job):
        if job.index == 1:
            raise KeyboardInterrupt
        return real(job)

    monkeypatch.setattr(generate_mod, "scene_part_bytes", second_scene_fails)
    assert CliRunner().invoke(main, args()).exit_code != 0
    monkeypatch.setattr(generate_mod, "scene_part_bytes", real)
    assert (tmp_path / "e.parquet.parts" / "00000.parquet").exists()
    other = args("e.parquet", "--seed", "5")
    one_line_error(
        CliRunner().invoke(main, other), "1 finished part(s) of a different run", "--restart"
    )
    result = CliRunner().invoke(main, [*other, "--restart"])
    assert result.exit_code == 0, result.output
    assert "reused" not in result.output
    fresh = CliRunner().invoke(main, args("fresh.parquet", "--seed", "5"))
    assert fresh.exit_code == 0, fresh.output
    assert (tmp_path / "e.parquet").read_bytes() == (tmp_path / "fresh.parquet").read_bytes()


# --- generate warns of a scene outside the scene roots ------------------------------------------


def test_generate_warns_of_a_scene_outside_the_roots_naming_the_flag(tmp_path, monkeypatch):
    monkeypatch.delenv("SOS_BENCH_SCENES_DIR", raising=False)
    scene = _write_map(tmp_path / "elsewhere")
    out = tmp_path / "data" / "e.parquet"
    result = CliRunner().invoke(
        main,
        ["generate", "--scene", str(scene), *GENERATE, *QUIET, "--out", str(out)],
    )
    assert result.exit_code == 0, result.output
    warnings = result.stderr.strip().splitlines()
    assert len(warnings) == 1 and warnings[0].startswith("warning: "), result.stderr
    assert str(scene) in warnings[0] and "outside the scene roots" in warnings[0]
    assert f"--scenes-dir DIR (DIR: {tmp_path.resolve() / 'elsewhere'})" in warnings[0]
    # the warning is right: evaluate refuses the scene without the flag and runs with it
    evaluate = _evaluate_args("random", out, tmp_path / "r.json")
    one_line_error(CliRunner().invoke(main, evaluate), "outside the scene roots")
    flagged = CliRunner().invoke(main, [*evaluate, "--scenes-dir", str(tmp_path / "elsewhere")])
    assert flagged.exit_code == 0, flagged.output


def test_generate_says_nothing_of_scenes_inside_the_roots(tmp_path, monkeypatch):
    monkeypatch.delenv("SOS_BENCH_SCENES_DIR", raising=False)
    scene = _write_map(tmp_path / "data" / "scenes")  # below the episode file's folder
    out = tmp_path / "data" / "e.parquet"
    scenes = ["--scene", str(scene), "--scene", "procedural:3"]
    result = CliRunner().invoke(main, ["generate", *scenes, *GENERATE, *QUIET, "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert result.stderr == ""


# --- the cell limit comes before the ceiling test of a mesh ---------------------------------------


def _export(mesh, path: Path) -> Path:
    mesh.export(path)
    return path


def _thin_mesh(size: float):
    """Two triangles size x size m at z = 0 and a 1 m box in the middle."""
    import trimesh

    floor = trimesh.Trimesh(
        vertices=[[0, 0, 0], [size, 0, 0], [size, size, 0], [0, size, 0]],
        faces=[[0, 1, 2], [0, 2, 3]],
    )
    box = trimesh.creation.box(extents=[1, 1, 1])
    box.apply_translation([size / 2, size / 2, 0.5])
    return trimesh.util.concatenate([floor, box])


def test_max_cells_refuses_a_huge_mesh_before_the_ceiling_test_allocates(tmp_path, monkeypatch):
    """900 x 900 m: 324 million cells. The default ceiling (auto) used to cast 13 million
    rays (2.6 GB, 11 s) before the refusal."""
    import time
    import tracemalloc

    from sos_bench.errors import SceneError
    from sos_bench.scenes import load_scene

    monkeypatch.delenv("SOS_BENCH_MAX_CELLS", raising=False)
    path = _export(_thin_mesh(900.0), tmp_path / "huge.ply")
    load_scene(str(path), ceiling="none")  # warm the imports; loading itself is cheap
    tracemalloc.start()
    began = time.perf_counter()
    try:
        with pytest.raises(SceneError, match=r"324,144,016 cells .*--max-cells"):
            load_scene(str(path))  # ceiling auto
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert time.perf_counter() - began < 5.0
    assert peak < 20_000_000, peak  # bytes: the refusal allocates nothing in proportion
    result = CliRunner().invoke(main, ["scenes", "info", str(path)])
    one_line_error(result, "huge.ply", "more than the limit of 25,000,000", "--max-cells")


# --- inverted normals get the hint about normals -----------------------------------------------


def _box_room(invert: bool):
    """A closed 10 x 10 m slab with four closed 2.5 m walls (every part watertight)."""
    import trimesh

    parts = []
    for extents, centre in [
        ([10, 10, 0.2], [5, 5, -0.1]),
        ([10, 0.2, 2.5], [5, 0.1, 1.25]),
        ([10, 0.2, 2.5], [5, 9.9, 1.25]),
        ([0.2, 10, 2.5], [0.1, 5, 1.25]),
        ([0.2, 10, 2.5], [9.9, 5, 1.25]),
    ]:
        box = trimesh.creation.box(extents=extents)
        box.apply_translation(centre)
        parts.append(box)
    mesh = trimesh.util.concatenate(parts)
    if invert:
        mesh.invert()
    return mesh


def _open_floor(invert: bool):
    import trimesh

    mesh = trimesh.Trimesh(
        vertices=[[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0]], faces=[[0, 1, 2], [0, 2, 3]]
    )
    if invert:
        mesh.invert()
    return mesh


def test_a_closed_mesh_wound_inward_gets_the_normals_hint(tmp_path):
    path = _export(_box_room(invert=True), tmp_path / "inverted.ply")
    line = one_line_error(
        CliRunner().invoke(main, ["scenes", "info", str(path)]),
        "inverted.ply",
        "closed parts wind inward",
        "normals inverted",
        "mesh.invert()",
    )
    assert "--floor-height" not in line and "--up" not in line  # not the other hint
    good = _export(_box_room(invert=False), tmp_path / "good.ply")
    assert CliRunner().invoke(main, ["scenes", "info", str(good)]).exit_code == 0


def test_an_open_floor_facing_down_gets_the_normals_hint_beside_the_up_axis(tmp_path):
    path = _export(_open_floor(invert=True), tmp_path / "down.ply")
    one_line_error(
        CliRunner().invoke(main, ["scenes", "info", str(path)]),
        "down.ply",
        "no floor found",
        "--up y",  # a lone downward quad may also be a ceiling seen with the wrong up axis
        "the faces of its floor (z = 0.00) face down (100 m^2",
        "normals inverted",
    )


def test_meshes_wound_outward_show_no_inverted_normals():
    from sos_bench.scenes.meshes import inverted_normals_reason

    for mesh in (_box_room(invert=False), _open_floor(invert=False), _thin_mesh(20.0)):
        assert inverted_normals_reason(mesh.vertices, mesh.faces) is None
    for mesh, certain in ((_box_room(invert=True), True), (_open_floor(invert=True), False)):
        found = inverted_normals_reason(mesh.vertices, mesh.faces)
        assert found is not None and found.certain is certain


# --- a progress bar while a big grid is computed ------------------------------------------------


class _Terminal:
    """A stderr that says it is a terminal (tqdm shows bars only there by default)."""

    def __init__(self):
        import io

        self.buffer = io.StringIO()

    def isatty(self):
        return True

    def write(self, text):
        return self.buffer.write(text)

    def flush(self):
        pass


def test_a_big_grid_shows_a_progress_bar_on_a_terminal_unless_quiet(monkeypatch):
    import sys

    import sos_bench.grid as grid_mod
    from sos_bench.scenes import load_scene

    scene = load_scene("procedural:3")
    reference = grid_mod.compute_grid(scene, progress=False)
    monkeypatch.setattr(grid_mod, "_RAY_BLOCK", 5_000)  # many ray blocks on a small scene
    monkeypatch.delenv(grid_mod.QUIET_ENV, raising=False)

    def bar_text(**options):
        terminal = _Terminal()
        monkeypatch.setattr(sys, "stderr", terminal)
        try:
            grid = grid_mod.compute_grid(scene, **options)
        finally:
            monkeypatch.setattr(sys, "stderr", sys.__stderr__)
        for name in ("free", "occupied", "floor"):  # the blocks change no cell
            assert np.array_equal(getattr(grid, name), getattr(reference, name)), name
        return terminal.buffer.getvalue()

    assert bar_text() == ""  # under GRID_PROGRESS_CELLS: no bar
    monkeypatch.setattr(grid_mod, "GRID_PROGRESS_CELLS", 1)
    shown = bar_text()
    assert f"grid of {scene.scene_id}:" in shown and "block/s" in shown
    with grid_mod.quiet_grids():
        assert bar_text() == ""
        assert grid_mod.os.environ[grid_mod.QUIET_ENV] == "1"
    assert grid_mod.QUIET_ENV not in grid_mod.os.environ  # restored
    assert bar_text(progress=False) == ""
    assert "grid of " in bar_text(progress=True)


def test_quiet_commands_pass_quiet_to_the_grids(tmp_path, monkeypatch):
    """generate and evaluate --quiet set $SOS_BENCH_QUIET while they run (local workers inherit
    it), and restore it after."""
    import sos_bench.grid as grid_mod
    from sos_bench.episodes import generate as generate_mod

    monkeypatch.delenv(grid_mod.QUIET_ENV, raising=False)
    seen = []
    real = generate_mod.scene_part_bytes

    def spy(job):
        seen.append(grid_mod.os.environ.get(grid_mod.QUIET_ENV))
        return real(job)

    monkeypatch.setattr(generate_mod, "scene_part_bytes", spy)
    args = ["generate", "--scene", "procedural:3", "--episodes-per-scene", "1", *QUIET]
    assert CliRunner().invoke(main, [*args, "--out", str(tmp_path / "e.parquet")]).exit_code == 0
    assert (
        CliRunner().invoke(main, [*args[:-1], "--out", str(tmp_path / "f.parquet")]).exit_code == 0
    )
    assert seen == ["1", None]
    assert grid_mod.QUIET_ENV not in grid_mod.os.environ


# --- docs --------------------------------------------------------------------------------------


def _doc_commands(doc: Path) -> list[list[str]]:
    import re
    import shlex

    commands = []
    for block in re.findall(r"```bash\n(.*?)```", doc.read_text(), flags=re.S):
        for line in block.splitlines():
            words = shlex.split(line, comments=True)
            if words[:1] == ["sos-bench"]:
                commands.append(words[1:])
    return commands


def test_the_surface_targets_examples_parse_with_their_required_options():
    import click

    commands = _doc_commands(ROOT / "docs" / "surface-targets.md")
    assert len(commands) >= 3
    for words in commands:
        group_ctx = main.make_context("sos-bench", list(words), resilient_parsing=True)
        command = main.get_command(group_ctx, words[0])
        assert command is not None, words
        try:
            command.make_context(words[0], list(words[1:]))
        except click.UsageError as err:  # a missing --out is one
            pytest.fail(f"sos-bench {' '.join(words)}: {err}")
    assert "--split test --mode all --out results/P.json" in " ".join(
        (ROOT / "docs" / "surface-targets.md").read_text().split()
    )


# --- train's progress bar stops at its total ----------------------------------------------------


def test_the_training_bar_stops_at_its_total_when_the_last_rollout_runs_past_it(tmp_path):
    """SB3 collects whole rollouts (n_steps x envs), so a run of 100 steps with 8 envs steps
    to 104 or beyond; the bar counted every env step and ran past its total."""
    from types import SimpleNamespace

    from sos_bench.learn.train import LearningCurve, make_callback

    envs = 8
    curve = LearningCurve(tmp_path / "learning_curve.csv", total=100, start=16)
    callback = make_callback(curve, tmp_path, every=10**9, envs=envs)
    model = SimpleNamespace(num_timesteps=16)
    callback.init_callback(model)
    step = {"rewards": np.zeros(envs), "dones": np.zeros(envs, bool), "infos": [{}] * envs}
    callback.on_training_start(step, {})
    counts = []
    try:
        for _ in range(20):  # to 176 steps
            model.num_timesteps += envs
            callback.on_step()
            counts.append(curve.bar.n)
    finally:
        curve.close()
    assert counts[0] == 24 and counts[-1] == 100 and max(counts) == 100
