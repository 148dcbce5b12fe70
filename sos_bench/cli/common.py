"""What the commands share: user errors as one line on stderr and exit status 2, the SCENE and
executor options, and the EPISODES / --dataset / --split resolution of the commands that read an
episode set."""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, ParamSpec, TypeVar

import click

from ..datasets import load_recipe
from ..errors import SosBenchError

F = TypeVar("F", bound=Callable[..., Any])
P = ParamSpec("P")
R = TypeVar("R")


def friendly_errors(fn: Callable[P, R]) -> Callable[P, R]:
    """Print a SosBenchError as one line on stderr and exit 2, without a traceback."""

    @functools.wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return fn(*args, **kwargs)
        except SosBenchError as err:
            click.echo(f"error: {err}", err=True)
            sys.exit(2)
        except OSError as err:
            # a file the command could not read or write (a read-only folder, a path below a
            # file, a lock that is a folder): the user's to fix, so one line, not a traceback
            click.echo(f"error: {os_error_line(err)}", err=True)
            sys.exit(2)

    return wrapper


def os_error_line(err: OSError) -> str:
    """``PATH: reason`` of an OSError (both paths of a failed rename)."""
    reason = err.strerror or str(err) or type(err).__name__
    paths = [str(p) for p in (err.filename, err.filename2) if p is not None]
    return f"{' -> '.join(paths)}: {reason}" if paths else reason


def _set_max_cells(ctx: click.Context, param: click.Parameter, value: int | None) -> int | None:
    # an environment variable, so that local workers and a local Ray runtime inherit it
    if value is not None:
        os.environ["SOS_BENCH_MAX_CELLS"] = str(value)
    return value


def max_cells_option(fn: F) -> F:
    """--max-cells: the largest grid a scene may make (grid.DEFAULT_MAX_CELLS)."""
    return click.option(
        "--max-cells",
        type=click.IntRange(1),
        default=None,
        expose_value=False,
        callback=_set_max_cells,
        metavar="N",
        help="Refuse a scene whose occupancy grid would have more than N cells "
        "(default: 25000000, or $SOS_BENCH_MAX_CELLS), before any "
        "memory is allocated.",
    )(fn)


CEILING_HELP = (
    "auto: a 2D map gets a ceiling at 2.51 m, a mesh without one over most of its "
    "floor gets one above its top (docs/spec.md section 3); none: as the file is; "
    "a HEIGHT in metres above the floor: a ceiling there."
)


def ceiling_option(fn: F) -> F:
    """--ceiling auto|none|HEIGHT (checked here: a bad value is a usage error)."""
    return click.option(
        "--ceiling",
        default="auto",
        show_default=True,
        metavar="auto|none|HEIGHT",
        callback=_check_ceiling,
        help=CEILING_HELP,
    )(fn)


def _check_ceiling(ctx: click.Context, param: click.Parameter, value: str) -> str:
    from ..errors import SosBenchError
    from ..scenes import parse_ceiling

    try:
        return parse_ceiling(value).text
    except SosBenchError as err:
        raise click.BadParameter(str(err)) from None


results_files_argument = click.argument(
    "results_files",
    nargs=-1,
    required=True,
    metavar="RESULTS.json...",
    type=click.Path(dir_okay=False, path_type=Path),
)
"""RESULTS.json...: results files written by evaluate (leaderboard, report)."""


def scene_options(fn: F) -> F:
    """The SCENE argument with --up, --floor-height, --ceiling and --max-cells (the scenes
    commands)."""
    fn = max_cells_option(fn)
    fn = ceiling_option(fn)
    fn = click.option(
        "--floor-height",
        type=float,
        default=None,
        help="Mesh files: z (after the up-axis conversion) of the floor to use; "
        "default: the lowest large floor.",
    )(fn)
    fn = click.option(
        "--up",
        type=click.Choice(["y", "z"]),
        default=None,
        help="Mesh files: the up axis of the file; default: detected from the "
        "geometry (Habitat/Gibson .glb files are y-up).",
    )(fn)
    fn = click.argument("scene", metavar="SCENE")(fn)
    return fn


scenes_dir_option = click.option(
    "--scenes-dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Where to find file scenes that moved since generation.",
)
"""--scenes-dir DIR: the commands that read an episode set's scenes again."""


def executor_options(fn: F) -> F:
    """--executor, --ray-address, --no-cache and --max-cells (generate and evaluate)."""
    fn = max_cells_option(fn)
    fn = click.option(
        "--no-cache",
        is_flag=True,
        help="Do not use the derived-data cache (grids; $SOS_BENCH_CACHE or "
        "~/.cache/sos-bench); SOS_BENCH_NO_CACHE=1 does the same. The cache "
        "never changes the output.",
    )(fn)
    fn = click.option(
        "--ray-address",
        default=None,
        metavar="ADDRESS",
        help="With --executor ray: the cluster to use (auto, HOST:PORT or "
        "ray://HOST:10001); default: a local Ray runtime with --workers "
        "CPUs. See docs/cluster.md.",
    )(fn)
    fn = click.option(
        "--executor",
        type=click.Choice(["local", "ray"]),
        default="local",
        show_default=True,
        help="Where the per-scene work runs: local processes, or Ray tasks "
        '(pip install "ray[default]"). Does not change the output.',
    )(fn)
    return fn


def condition_options(fn: F) -> F:
    """--visibility, --depth-noise and --actuation-noise (sos_bench.conditions)."""
    from ..noise import ACTUATION_NOISE_MODELS, DEPTH_NOISE_MODELS
    from ..visibility import VISIBILITY_RULES

    fn = click.option(
        "--actuation-noise",
        type=click.Choice(list(ACTUATION_NOISE_MODELS)),
        default="none",
        show_default=True,
        help="Executed motion differs from the commanded one (seeded per episode) and the "
        "target vector comes from drifting odometry; locobot: habitat-sim's LoCoBot model "
        "(docs/spec.md section 15).",
    )(fn)
    fn = click.option(
        "--depth-noise",
        type=click.Choice(list(DEPTH_NOISE_MODELS)),
        default="none",
        show_default=True,
        help="Seeded noise on the policy's depth image: stereo (ZED 2i-like) or kinect "
        "(Kinect v1); the success test stays noise-free (docs/spec.md section 15).",
    )(fn)
    fn = click.option(
        "--visibility",
        type=click.Choice(list(VISIBILITY_RULES)),
        default="geometric",
        show_default=True,
        help="The success test and the ground truth: geometric line of sight, the paper's "
        "depth-pixel rule (depth) or its 5 x 5 window (depth5x5); docs/spec.md section 6.",
    )(fn)
    return fn


def episodes_path(episodes: str | None, dataset: str | None, split: str | None) -> Path:
    """The episode file of --episodes FILE, or of --dataset NAME --split SPLIT (its committed
    split); a UsageError unless exactly one of them is given."""
    if bool(episodes) == bool(dataset):
        raise click.UsageError(
            "give either --episodes FILE.parquet or --dataset NAME --split SPLIT"
        )
    if episodes:
        return Path(episodes)
    if not split or not dataset:
        raise click.UsageError("--dataset needs --split (e.g. --split test)")
    return load_recipe(dataset).split(split).committed_file()
