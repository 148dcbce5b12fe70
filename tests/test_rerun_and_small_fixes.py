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
from click.testing import CliRunner

from sos_bench.cli import main
from sos_bench.errors import SosBenchError
from sos_bench.executors import LocalExecutor, Shard, run_resumable

ROOT = Path(__file__).resolve().parents[1]


def _one_line_error(result, *needles):
    """The CLI failed with exit status 2 and one 'error: ...' line naming every needle."""
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert "Traceback" not in result.output
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


# --- run_resumable: a folder without finished parts is taken over -------------------------------


def square_parts(numbers, emit):
    for n in numbers:
        emit(f"{n:03d}.txt", str(n * n).encode())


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


def toy_run(out, key, *, compute=square_parts, restart=False):
    numbers = list(range(6))
    todo_seen = {}

    def plan(folder):
        todo = [n for n in numbers if not folder.part(f"{n:03d}.txt").exists()]
        todo_seen["todo"] = todo
        return [
            Shard((todo[i : i + 2],), parts=len(todo[i : i + 2])) for i in range(0, len(todo), 2)
        ]

    def merge(folder):
        total = sum(int(folder.part(f"{n:03d}.txt").read_text()) for n in numbers)
        Path(out).write_text(str(total))
        return total

    result = run_resumable(
        out,
        key,
        plan,
        compute,
        merge,
        total=len(numbers),
        executor=LocalExecutor(1),
        progress=False,
        restart=restart,
    )
    return result, todo_seen["todo"]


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


FAILS_AT = """
import os

class P:
    def reset(self, *, seed):
        self.resets = getattr(self, "resets", 0) + 1
        if str(self.resets) == os.environ.get("SOS_TEST_FAIL_AT"):
            raise RuntimeError("interrupted")
    def act(self, obs):
        return [1.0, 0.0, 1.0]
"""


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
    _one_line_error(CliRunner().invoke(main, _evaluate_args(f"{plugin}:P", map_episodes, out)))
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
    _one_line_error(CliRunner().invoke(main, _evaluate_args(f"{plugin}:P", map_episodes, out)))
    assert len(list((tmp_path / "r.json.parts").glob("cs-*.json"))) == 1
    args = _evaluate_args("random", map_episodes, out)
    _one_line_error(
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
    _one_line_error(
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
    _one_line_error(CliRunner().invoke(main, evaluate), "outside the scene roots")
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
