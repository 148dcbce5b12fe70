"""`sos-bench export` and `sos-bench import`: episode sets to and from other formats (habitat).

Thin click commands over ``sos_bench.interop``; ``sos_bench.cli`` registers them on ``main``.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from ..interop.habitat import GOAL_RADIUS, export_habitat, import_habitat
from ..io_utils import atomic_write_text
from .common import friendly_errors

FORMATS = ["habitat"]


@click.command("export")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(FORMATS),
    default="habitat",
    show_default=True,
    help="Dataset format to write: habitat = habitat-lab PointNav-v1 "
    "(OUT_DIR/SPLIT/SPLIT.json.gz + OUT_DIR/SPLIT/content/SCENE.json.gz).",
)
@click.argument("episodes_file", metavar="EPISODES", type=click.Path(path_type=Path))
@click.argument("out_dir", metavar="OUT_DIR", type=click.Path(file_okay=False, path_type=Path))
@click.option(
    "--scenes-dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Where to find file scenes that moved since the episodes were generated.",
)
@click.option(
    "--scenes-out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Write y-up .glb copies of the scenes habitat cannot load as they are "
    "(procedural scenes, ROS maps, z-up or non-glTF meshes) into this folder "
    "(put it, or its contents, under habitat's scenes_dir).",
)
@click.option(
    "--scene-prefix",
    default="",
    show_default=True,
    help="Prefix of every habitat scene_id, to match the layout below habitat's "
    "scenes_dir (e.g. 'sos/').",
)
@click.option(
    "--goal-radius",
    type=float,
    default=GOAL_RADIUS,
    show_default=True,
    help="Radius written on each goal (m; habitat's PointNav success distance).",
)
@friendly_errors
def export_command(
    fmt: str,
    episodes_file: Path,
    out_dir: Path,
    scenes_dir: str | None,
    scenes_out: Path | None,
    scene_prefix: str,
    goal_radius: float,
) -> None:
    """Export an episode file or folder for another simulator (habitat-lab PointNav-v1).

    Positions are converted to habitat's y-up frame ((x, y, z) -> (x, z, -y)), the start yaw to
    habitat's agent quaternion, the goal is the target's floor point, and our ground truth
    (target height, inspection path length, ...) is kept in each episode's info. Our success
    rule (the target is visible) is not habitat's (STOP near the goal): evaluate with
    `sos-bench evaluate`, see docs/habitat.md.
    """
    report = export_habitat(
        episodes_file,
        out_dir,
        scenes_dir=scenes_dir,
        scenes_out=scenes_out,
        scene_prefix=scene_prefix,
        goal_radius=goal_radius,
    )
    for line in report.summary_lines():
        click.echo(line, err=line.startswith("warning:"))


@click.command("import")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(FORMATS),
    default="habitat",
    show_default=True,
    help="Dataset format to read: habitat = habitat-lab PointNav-v1.",
)
@click.argument(
    "dataset", metavar="DATASET.json.gz", type=click.Path(dir_okay=False, path_type=Path)
)
@click.option(
    "--scenes-dir",
    type=click.Path(file_okay=False),
    required=True,
    help="Folder the dataset's scene_ids are relative to (habitat's scenes_dir, "
    "e.g. data/scene_datasets).",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Output episode file (Parquet, schema v1; written atomically).",
)
@click.option(
    "--seed",
    type=int,
    default=0,
    show_default=True,
    help="Root seed of the target heights drawn for episodes without one.",
)
@click.option(
    "--target-height",
    type=float,
    default=None,
    help="Target height above the floor (m) for episodes without one; default: "
    "uniform in the spec's range, seeded per episode.",
)
@click.option(
    "--split",
    default=None,
    help="Split name to record (default: the episode's own when exported by "
    "sos-bench, else the dataset file's name, e.g. val).",
)
@click.option(
    "--report",
    "report_file",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also write the full report (every dropped and reported episode id) as JSON.",
)
@friendly_errors
def import_command(
    fmt: str,
    dataset: Path,
    scenes_dir: str,
    out: Path,
    seed: int,
    target_height: float | None,
    split: str | None,
    report_file: Path | None,
) -> None:
    """Import a habitat-lab PointNav dataset and compute our ground truth for each episode.

    The target is the goal's floor point at the target height; the start is snapped to the
    navigable grid when within 0.1 m. Episodes without a ground truth (start off the grid,
    another storey, target unreachable, no viewpoint sees it) are dropped; episodes outside our
    distance/ratio bounds or visible from the start are kept. Both are listed.
    """
    report = import_habitat(
        dataset, scenes_dir, out, seed=seed, target_height=target_height, split=split
    )
    for line in report.summary_lines():
        click.echo(line)
    if report_file:
        atomic_write_text(report_file, json.dumps(report.to_dict(), indent=2, sort_keys=True))
        click.echo(f"wrote {report_file}")
