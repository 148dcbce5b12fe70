"""`sos-bench scenes info|grid|show|render`: look at a scene before sampling episodes on it."""

from __future__ import annotations

import json
from pathlib import Path

import click

from .common import friendly_errors, scene_options


def _load(scene_arg, up, floor_height, ceiling):
    from ..scenes import load_scene

    return load_scene(scene_arg, up=up, floor_height=floor_height, ceiling=ceiling)


@click.group("scenes")
def scenes() -> None:
    """Inspect scenes: summary, occupancy grid, top-down picture, depth images."""


@scenes.command("info")
@scene_options
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@friendly_errors
def scenes_info(
    scene: str, up: str | None, floor_height: float | None, ceiling: str, as_json: bool
) -> None:
    """Print extent, triangle count, free area and islands of SCENE."""
    from ..context import scene_grid
    from ..summary import format_summary, scene_summary

    s = _load(scene, up, floor_height, ceiling)
    summary = scene_summary(s, scene_grid(s))
    click.echo(json.dumps(summary, indent=2) if as_json else format_summary(summary))


@scenes.command("grid")
@scene_options
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Output .npz with arrays free, occupied, resolution, origin.",
)
@friendly_errors
def scenes_grid(
    scene: str, up: str | None, floor_height: float | None, ceiling: str, out: Path
) -> None:
    """Write the occupancy grid of SCENE as .npz (free, occupied, resolution, origin)."""
    from ..context import scene_grid

    grid = scene_grid(_load(scene, up, floor_height, ceiling))
    grid.save_npz(out)
    click.echo(
        f"wrote {out} ({grid.shape[0]} x {grid.shape[1]} cells, {grid.free.sum()} navigable)"
    )


@scenes.command("show")
@scene_options
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Output picture (.png).",
)
@friendly_errors
def scenes_show(
    scene: str, up: str | None, floor_height: float | None, ceiling: str, out: Path
) -> None:
    """Draw a top-down picture of SCENE: free grey, obstacles white, islands tinted, scale bar."""
    from ..context import scene_grid
    from ..plots import save_grid_picture

    s = _load(scene, up, floor_height, ceiling)
    grid = scene_grid(s)
    save_grid_picture(
        grid,
        out,
        title=f"{s.scene_id}: {grid.free.sum() * grid.resolution**2:.1f}"
        f" m^2 navigable, {grid.island_count} island(s)",
    )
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
@click.option(
    "--pose",
    required=True,
    callback=_parse_pose,
    metavar="X,Y,YAW",
    help="Camera pose: world x, y (m) and yaw (rad, counter-clockwise from +x).",
)
@click.option("--width", type=click.IntRange(1, 4096), default=128, show_default=True)
@click.option("--height", type=click.IntRange(1, 4096), default=128, show_default=True)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Output .npy (float32 z-depth, metres, row 0 at the top).",
)
@click.option("--png", is_flag=True, help="Also write a greyscale PNG beside the .npy.")
@friendly_errors
def scenes_render(
    scene: str,
    up: str | None,
    floor_height: float | None,
    ceiling: str,
    pose: tuple[float, float, float],
    width: int,
    height: int,
    out: Path,
    png: bool,
) -> None:
    """Render the z-depth image seen from POSE in SCENE (camera at the spec's height, level)."""
    import numpy as np

    from ..camera import DepthCamera
    from ..io_utils import atomic_path
    from ..plots import save_depth_png

    s = _load(scene, up, floor_height, ceiling)
    cam = DepthCamera(s, width=width, height=height)
    depth = cam.render([pose])[0]
    with atomic_path(out) as tmp, open(tmp, "wb") as fh:
        np.save(fh, depth)
    click.echo(f"wrote {out} ({height} x {width}, depth {depth.min():.2f}-{depth.max():.2f} m)")
    if png:
        png_path = out.with_suffix(".png")
        save_depth_png(depth, cam.spec.max_depth, png_path)
        click.echo(f"wrote {png_path}")
