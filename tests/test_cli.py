"""The command line as a user meets it: help, version, outputs, and bad input without tracebacks."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from shared_scenes import SCENES as SHARED

from sos_bench import __version__
from sos_bench.cli import main


def run(*args):
    result = CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)
    return result


def test_version_and_help_on_every_command():
    from sos_bench.spec import SPEC_VERSION

    version = run("--version").output
    assert __version__ in version and f"spec {SPEC_VERSION}" in version
    for cmd in (
        ["--help"],
        ["scenes", "--help"],
        ["scenes", "info", "--help"],
        ["scenes", "grid", "--help"],
        ["scenes", "show", "--help"],
        ["scenes", "render", "--help"],
        ["generate", "--help"],
        ["stats", "--help"],
        ["show", "--help"],
        ["demo", "--help"],
    ):
        r = run(*cmd)
        assert r.exit_code == 0 and "Usage:" in r.output, cmd


def test_console_script_is_installed():
    exe = Path(sys.executable).parent / "sos-bench"
    out = subprocess.run([str(exe), "--version"], capture_output=True, text=True, check=True)
    assert __version__ in out.stdout


def test_scenes_info_grid_show_render(tmp_path):
    r = run("scenes", "info", "procedural:3", "--json")
    assert r.exit_code == 0, r.output
    info = json.loads(r.output)
    assert info["triangles"] > 0 and info["islands"] >= 1 and info["free_area_m2"] > 10
    r = run("scenes", "grid", "procedural:3", "--out", tmp_path / "g.npz")
    assert r.exit_code == 0
    with np.load(tmp_path / "g.npz") as g:
        assert sorted(g.files) == ["free", "occupied", "origin", "resolution"]
    r = run("scenes", "show", "procedural:3", "--out", tmp_path / "g.png")
    assert r.exit_code == 0 and (tmp_path / "g.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    free = np.argwhere(np.load(tmp_path / "g.npz")["free"])[0]
    x = float(np.load(tmp_path / "g.npz")["origin"][0] + (free[1] + 0.5) * 0.05)
    y = float(np.load(tmp_path / "g.npz")["origin"][1] + (free[0] + 0.5) * 0.05)
    r = run(
        "scenes",
        "render",
        "procedural:3",
        "--pose",
        f"{x},{y},-1.0",
        "--width",
        32,
        "--height",
        24,
        "--out",
        tmp_path / "d.npy",
        "--png",
    )
    assert r.exit_code == 0, r.output
    depth = np.load(tmp_path / "d.npy")
    assert depth.shape == (24, 32) and depth.dtype == np.float32
    assert (tmp_path / "d.png").exists()


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["scenes", "info", "missing.glb"], "missing.glb"),
        (["scenes", "info", "missing.yaml"], "missing.yaml"),
        (["scenes", "info", "procedural:abc"], "not an integer"),
        (["scenes", "info", "notes.txt"], "unsupported file type"),
        (["stats", "missing.parquet"], "missing.parquet"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, fragment):
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2, r.output
    assert fragment in r.output and "Traceback" not in r.output


def test_map_with_no_free_space_and_all_ceiling_mesh(tmp_path):
    import trimesh
    from PIL import Image

    Image.fromarray(np.zeros((20, 20), np.uint8)).save(tmp_path / "black.pgm")
    (tmp_path / "black.yaml").write_text(
        "image: black.pgm\nresolution: 0.05\n"
        "origin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\n"
        "free_thresh: 0.196\n"
    )
    r = CliRunner().invoke(main, ["scenes", "info", str(tmp_path / "black.yaml")])
    assert r.exit_code == 2 and "black" in r.output and "free" in r.output
    ceiling = trimesh.Trimesh(
        [[0, 0, 2.5], [5, 0, 2.5], [5, 5, 2.5], [0, 5, 2.5]], [[0, 2, 1], [0, 3, 2]]
    )  # facing down
    ceiling.export(tmp_path / "ceiling.ply")
    r = CliRunner().invoke(main, ["scenes", "info", str(tmp_path / "ceiling.ply"), "--up", "z"])
    assert r.exit_code == 2 and "ceiling.ply" in r.output and "Traceback" not in r.output


def test_a_real_building_through_the_cli(tmp_path):
    assert SHARED.is_dir(), f"{SHARED} is missing: the real scenes must be there"
    r = run("scenes", "info", SHARED / "aws_small_house_3d" / "small_house_collision.glb", "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)["free_area_m2"] > 50


def test_generate_stats_show(tmp_path):
    out = tmp_path / "e.parquet"
    r = run(
        "generate",
        "--scene",
        "procedural:3",
        "--episodes-per-scene",
        3,
        "--seed",
        1,
        "--out",
        out,
        "--workers",
        1,
        "--quiet",
    )
    assert r.exit_code == 0, r.output
    assert "3 episodes" in r.output and "rejections" in r.output
    r = run("stats", out, "--plot", tmp_path / "s.png")
    assert r.exit_code == 0 and "inspection / navigation" in r.output
    from sos_bench.episodes import read_episodes

    eid = read_episodes(out)[0][0].episode_id
    r = run("show", out, "--episode", eid, "--out", tmp_path / "ep.png")
    assert r.exit_code == 0 and (tmp_path / "ep.png").exists()
    r = CliRunner().invoke(main, ["show", str(out), "--episode", "nope", "--out", "x.png"])
    assert r.exit_code == 2 and "nope" in r.output
    r = CliRunner().invoke(main, ["show", str(out), "--episode", "0", "--out", "x.png"])
    assert (
        r.exit_code == 2
        and f"Its ids look like {read_episodes(out)[0][0].episode_id!r}" in r.output
    )
    r = CliRunner().invoke(main, ["generate", "--out", str(tmp_path / "x.parquet")])
    assert r.exit_code == 2 and "either --scene" in r.output
    r = CliRunner().invoke(
        main,
        [
            "generate",
            "--dataset",
            "sos-procedurl-v1",
            "--split",
            "test",
            "--out",
            str(tmp_path / "x.parquet"),
        ],
    )
    assert r.exit_code == 2 and "Did you mean 'sos-procedural-v1'" in r.output


def test_every_episodes_argument_takes_a_file_or_a_folder():
    import click

    def commands(group, prefix=()):
        for name, command in group.commands.items():
            if isinstance(command, click.Group):
                yield from commands(command, (*prefix, name))
            else:
                yield (*prefix, name), command

    seen = []
    for name, command in commands(main):
        for param in command.params:
            if param.name in ("episodes", "episodes_file"):
                seen.append(name)
                assert isinstance(param.type, click.Path) and param.type.dir_okay, name
                assert param.type.file_okay, name
    assert {("evaluate",), ("stats",), ("show",), ("export",), ("train",)} <= set(seen)
