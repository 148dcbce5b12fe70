"""The `sos-bench` command line: thin click commands over the library (no logic of their own)."""

from __future__ import annotations

import functools
import json
import sys
from pathlib import Path

import click

from . import __version__
from .errors import SosBenchError


def _friendly_errors(fn):
    """Print a SosBenchError as one line on stderr and exit 2, without a traceback."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except SosBenchError as err:
            click.echo(f"error: {err}", err=True)
            sys.exit(2)

    return wrapper


def scene_options(fn):
    fn = click.option("--floor-height", type=float, default=None,
                      help="Mesh files: z (after the up-axis conversion) of the floor to use; "
                           "default: the lowest large floor.")(fn)
    fn = click.option("--up", type=click.Choice(["y", "z"]), default=None,
                      help="Mesh files: the up axis of the file; default: detected from the "
                           "geometry (Habitat/Gibson .glb files are y-up).")(fn)
    fn = click.argument("scene", metavar="SCENE")(fn)
    return fn


def _load(scene_arg, up, floor_height):
    from .scenes import load_scene

    return load_scene(scene_arg, up=up, floor_height=floor_height)


def _grid(scene):
    from .errors import NoFreeSpaceError
    from .grid import compute_grid

    grid = compute_grid(scene)
    if not grid.free.any():
        raise NoFreeSpaceError(scene.source, "no navigable cell after eroding free space by the "
                               "agent radius; check the floor height (--floor-height) and the "
                               "up axis (--up)")
    return grid


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="sos-bench")
def main():
    """sos-bench: the benchmark for perceptive inspection.

    A robot must reach, by the shortest path, any viewpoint from which a 3D target is visible.
    SCENE arguments take three forms: a mesh file (.glb/.gltf/.obj/.ply), a ROS map YAML, or
    procedural:SEED (the embedded default apartments).
    """


@main.group()
def scenes():
    """Inspect scenes: summary, occupancy grid, top-down picture, depth images."""


@scenes.command("info")
@scene_options
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@_friendly_errors
def scenes_info(scene, up, floor_height, as_json):
    """Print extent, triangle count, free area and islands of SCENE."""
    from .summary import format_summary, scene_summary

    s = _load(scene, up, floor_height)
    summary = scene_summary(s, _grid(s))
    click.echo(json.dumps(summary, indent=2) if as_json else format_summary(summary))


@scenes.command("grid")
@scene_options
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Output .npz with arrays free, occupied, resolution, origin.")
@_friendly_errors
def scenes_grid(scene, up, floor_height, out):
    """Write the occupancy grid of SCENE as .npz (free, occupied, resolution, origin)."""
    grid = _grid(_load(scene, up, floor_height))
    grid.save_npz(out)
    click.echo(f"wrote {out} ({grid.shape[0]} x {grid.shape[1]} cells, "
               f"{grid.free.sum()} navigable)")


@scenes.command("show")
@scene_options
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Output picture (.png).")
@_friendly_errors
def scenes_show(scene, up, floor_height, out):
    """Draw a top-down picture of SCENE: free grey, obstacles white, islands tinted, scale bar."""
    from .plots import save_grid_picture

    s = _load(scene, up, floor_height)
    grid = _grid(s)
    save_grid_picture(grid, out, title=f"{s.scene_id}: {grid.free.sum() * grid.resolution**2:.1f}"
                                       f" m^2 navigable, {grid.island_count} island(s)")
    click.echo(f"wrote {out}")


def _parse_pose(ctx, param, value):
    try:
        parts = [float(p) for p in value.split(",")]
    except ValueError:
        parts = []
    if len(parts) != 3:
        raise click.BadParameter(f"expected X,Y,YAW (metres, metres, radians), got {value!r}")
    return parts


@scenes.command("render")
@scene_options
@click.option("--pose", required=True, callback=_parse_pose, metavar="X,Y,YAW",
              help="Camera pose: world x, y (m) and yaw (rad, counter-clockwise from +x).")
@click.option("--width", type=click.IntRange(1, 4096), default=128, show_default=True)
@click.option("--height", type=click.IntRange(1, 4096), default=128, show_default=True)
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Output .npy (float32 z-depth, metres, row 0 at the top).")
@click.option("--png", is_flag=True, help="Also write a greyscale PNG beside the .npy.")
@_friendly_errors
def scenes_render(scene, up, floor_height, pose, width, height, out, png):
    """Render the z-depth image seen from POSE in SCENE (camera at the spec's height, level)."""
    import numpy as np

    from .camera import DepthCamera
    from .io_utils import atomic_path
    from .plots import save_depth_png

    s = _load(scene, up, floor_height)
    cam = DepthCamera(s, width=width, height=height)
    depth = cam.render([pose])[0]
    with atomic_path(out) as tmp:
        with open(tmp, "wb") as fh:
            np.save(fh, depth)
    click.echo(f"wrote {out} ({height} x {width}, depth {depth.min():.2f}-{depth.max():.2f} m)")
    if png:
        png_path = out.with_suffix(".png")
        save_depth_png(depth, cam.spec.max_depth, png_path)
        click.echo(f"wrote {png_path}")


@main.command()
@click.option("--seed", type=int, default=0, show_default=True, help="Procedural scene seed.")
@click.option("--out-dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("out/demo"), show_default=True)
@_friendly_errors
def demo(seed, out_dir):
    """The main job on the embedded default: a procedural apartment, its summary and picture."""
    from .plots import save_grid_picture
    from .summary import format_summary, scene_summary

    s = _load(f"procedural:{seed}", None, None)
    grid = _grid(s)
    click.echo(format_summary(scene_summary(s, grid)))
    out_dir.mkdir(parents=True, exist_ok=True)
    picture = out_dir / f"{s.scene_id}.png"
    save_grid_picture(grid, picture, title=f"{s.scene_id} (top-down)")
    click.echo(f"wrote {picture}")


if __name__ == "__main__":
    main()
