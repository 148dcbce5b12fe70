"""`sos-bench generate`, `stats` and `show`: make an episode set, summarise it, draw one episode."""

from __future__ import annotations

import json
from pathlib import Path

import click

from ..episodes.generate import DEFAULT_EPISODES_PER_SCENE, DEFAULT_SEED, DEFAULT_SPLIT
from ..episodes.sampling import SamplingParameters
from ..episodes.tour_sampling import TourSamplingParameters
from ..modes import Mode
from .common import ceiling_option, executor_options, friendly_errors, scenes_dir_option

SAMPLING = SamplingParameters()
"""The default sampling rules (the options' defaults)."""
TOUR_SAMPLING = TourSamplingParameters()
"""The default rules of tour episodes (``--targets``)."""


@click.command("generate")
@click.option(
    "--scene",
    "scene_args",
    multiple=True,
    metavar="SCENE",
    help="A scene to sample in (repeatable). Either --scene or --dataset.",
)
@click.option("--dataset", default=None, help="A dataset recipe name, e.g. sos-procedural-v1.")
@click.option(
    "--split",
    default=None,
    help="With --dataset: the split (train, val, test). "
    f"With --scene: the split name to record (default: {DEFAULT_SPLIT}).",
)
@click.option(
    "--episodes-per-scene",
    type=click.IntRange(1),
    default=None,
    help=f"Episodes per scene (default: the recipe's, or {DEFAULT_EPISODES_PER_SCENE}).",
)
@click.option(
    "--seed", type=int, default=None, help=f"Root seed (default: the recipe's, or {DEFAULT_SEED})."
)
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    required=True,
    help="Output: FILE.parquet for one Parquet file, any other name for a folder of "
    "one Parquet file per scene (a dataset for pyarrow, pandas, polars, duckdb); "
    "written atomically.",
)
@click.option(
    "--workers",
    type=click.IntRange(1),
    default=None,
    help="Processes across scenes (default: all cores; with --executor ray, the "
    "local Ray runtime's CPUs). Does not change the output.",
)
@click.option(
    "--scenes-dir",
    type=click.Path(file_okay=False),
    default=None,
    help="With --dataset: the folder holding the recipe's file scenes.",
)
@click.option(
    "--min-distance",
    type=float,
    default=SAMPLING.min_distance,
    show_default=True,
    help="Smallest floor-plane distance S-T (m).",
)
@click.option(
    "--max-distance",
    type=float,
    default=SAMPLING.max_distance,
    show_default=True,
    help="Largest floor-plane distance S-T (m).",
)
@click.option(
    "--min-ratio",
    type=float,
    default=SAMPLING.min_ratio,
    show_default=True,
    help="Smallest geodesic / Euclidean ratio.",
)
@click.option(
    "--max-ratio",
    type=float,
    default=SAMPLING.max_ratio,
    show_default=True,
    help="Largest geodesic / Euclidean ratio.",
)
@click.option(
    "--min-island-area",
    type=float,
    default=SAMPLING.min_island_area,
    show_default=True,
    help="Islands of navigable space smaller than this (m^2) are not sampled.",
)
@click.option(
    "--max-attempts",
    type=click.IntRange(1),
    default=SAMPLING.max_attempts,
    show_default=True,
    help="Attempts per episode before a scene is declared unable to give one.",
)
@click.option(
    "--up",
    type=click.Choice(["y", "z"]),
    default=None,
    help="Mesh scenes: the up axis (default: detected).",
)
@click.option(
    "--target-kind",
    type=click.Choice(["point", "surface"]),
    default=None,
    help="point: the paper's targets in free space; surface: points on walls and furniture "
    "faces, read from in front (docs/spec.md section 16). Default: the recipe's, or point.",
)
@click.option(
    "--targets",
    default=None,
    metavar="K[,K...]",
    help="Make tour episodes of K targets each (1-5), or a list like 2,3,4,5 cycled by "
    "episode (docs/spec.md, Tour episodes; schema v3). Default: the recipe's, or none "
    "(single-target episodes).",
)
@click.option(
    "--min-separation",
    type=float,
    default=None,
    help="With tour episodes: smallest floor-plane distance between two targets (m; "
    f"default {TOUR_SAMPLING.min_separation}). --min-distance and --max-distance bound each "
    f"target's distance from S (defaults {TOUR_SAMPLING.min_distance} and "
    f"{TOUR_SAMPLING.max_distance} for tours).",
)
@ceiling_option
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option(
    "--restart",
    is_flag=True,
    help="Discard the finished scenes that an earlier run left under <out>.parts/ "
    "(this command's or another's) instead of resuming them.",
)
@executor_options
@friendly_errors
def generate(
    scene_args: tuple[str, ...],
    dataset: str | None,
    split: str | None,
    episodes_per_scene: int | None,
    seed: int | None,
    out: Path,
    workers: int | None,
    scenes_dir: str | None,
    min_distance: float,
    max_distance: float,
    min_ratio: float,
    max_ratio: float,
    min_island_area: float,
    max_attempts: int,
    up: str | None,
    target_kind: str | None,
    targets: str | None,
    min_separation: float | None,
    ceiling: str,
    quiet: bool,
    restart: bool,
    executor: str,
    ray_address: str | None,
    no_cache: bool,
) -> None:
    """Sample start/target episodes with ground truth and write them as Parquet (schema v1; v2
    with --target-kind surface; tour episodes of several targets, schema v3, with --targets).

    Rerunning the same command after an interruption reuses the finished scenes (--restart
    discards them); the same arguments give the same bytes whatever the number of workers or
    the executor.
    """
    from ..cache import CacheSettings
    from ..datasets import load_recipe
    from ..episodes.generate import generate_episode_set, scene_jobs
    from ..executors import make_executor
    from ..grid import quiet_grids

    if bool(scene_args) == bool(dataset):
        raise click.UsageError("give either --scene SCENE (repeatable) or --dataset NAME")
    info: dict[str, object] = {}
    if dataset:
        if not split:
            raise click.UsageError("--dataset needs --split (e.g. --split test)")
        recipe_split = load_recipe(dataset).split(split, scenes_dir)
        scene_list = list(recipe_split.scenes)
        sources = list(recipe_split.sources)  # recorded: portable, not this machine's paths
        episodes_per_scene = episodes_per_scene or recipe_split.episodes_per_scene
        seed = recipe_split.seed if seed is None else seed
        target_kind = target_kind or recipe_split.target_kind
        counts = _target_counts(targets) if targets else recipe_split.targets
        info = {"dataset": dataset}
    else:
        scene_list, sources = list(scene_args), None
        split = split or DEFAULT_SPLIT
        episodes_per_scene = episodes_per_scene or DEFAULT_EPISODES_PER_SCENE
        seed = DEFAULT_SEED if seed is None else seed
        counts = _target_counts(targets) if targets else ()
    given = _given_options()
    params: SamplingParameters | TourSamplingParameters
    try:
        if counts:
            for name in ("min_ratio", "max_ratio"):
                if name in given:
                    raise click.UsageError(
                        f"--{name.replace('_', '-')} does not apply to tour episodes (--targets)"
                    )
            params = TourSamplingParameters(
                targets=counts,
                min_distance=min_distance
                if "min_distance" in given
                else TOUR_SAMPLING.min_distance,
                max_distance=max_distance
                if "max_distance" in given
                else TOUR_SAMPLING.max_distance,
                min_separation=TOUR_SAMPLING.min_separation
                if min_separation is None
                else min_separation,
                min_island_area=min_island_area,
                max_attempts=max_attempts
                if "max_attempts" in given
                else TOUR_SAMPLING.max_attempts,
                target_kind=target_kind or "point",
            )
        elif min_separation is not None:
            raise click.UsageError("--min-separation needs --targets (tour episodes)")
        else:
            params = SamplingParameters(
                min_distance=min_distance,
                max_distance=max_distance,
                min_ratio=min_ratio,
                max_ratio=max_ratio,
                min_island_area=min_island_area,
                max_attempts=max_attempts,
                target_kind=target_kind or "point",
            )
    except ValueError as err:
        raise click.UsageError(str(err)) from None
    info.update({"split": split, "seed": seed})
    jobs = scene_jobs(
        scene_list, episodes_per_scene, seed, split, params, up=up, ceiling=ceiling, sources=sources
    )
    with (
        quiet_grids(quiet),
        make_executor(executor, workers=workers, ray_address=ray_address) as runner,
    ):
        report = generate_episode_set(
            jobs,
            out,
            executor=runner,
            generator_info=info,
            cache=CacheSettings.from_env(disable=no_cache),
            progress=not quiet,
            restart=restart,
        )
    click.echo(
        f"wrote {out}: {report.episodes} episodes from {report.scenes} scene(s)"
        + (f" ({report.reused_scenes} reused from an earlier run)" if report.reused_scenes else "")
    )
    click.echo("rejections: " + ", ".join(f"{k} {v}" for k, v in report.rejections.items()))
    _warn_of_scenes_outside_the_roots(jobs, out, dataset)


def _target_counts(text: str) -> tuple[int, ...]:
    """--targets: K or a comma-separated list of K (1 to MAX_TOUR_TARGETS)."""
    from ..episodes.tour_schema import MAX_TOUR_TARGETS

    try:
        counts = tuple(int(part) for part in text.split(","))
    except ValueError:
        counts = ()
    if not counts or not all(1 <= k <= MAX_TOUR_TARGETS for k in counts):
        raise click.BadParameter(
            f"{text!r}: give K or a list like 2,3,4,5, each from 1 to {MAX_TOUR_TARGETS}",
            param_hint="--targets",
        )
    return counts


def _given_options() -> set[str]:
    """The options of the running command given on the command line (not their defaults)."""
    from click.core import ParameterSource

    ctx = click.get_current_context()
    return {
        name
        for name in ctx.params
        if ctx.get_parameter_source(name) not in (ParameterSource.DEFAULT, None)
    }


def _warn_of_scenes_outside_the_roots(jobs: list, out: Path, dataset: str | None) -> None:
    """One line on stderr when a file scene of the new episode set lies outside the scene roots
    that `evaluate` will search for it (``episodes.resolve``: the set's folder,
    $SOS_BENCH_SCENES_DIR, the recipe's scenes folder, the shipped buildings), naming the
    ``--scenes-dir`` that `evaluate` will need: it refuses such a scene otherwise."""
    from ..datasets import recipe_scenes_root
    from ..episodes.resolve import resolve_scene_source, scene_roots
    from ..errors import SceneError
    from ..scenes import is_procedural_source

    roots = scene_roots(episodes_path=out, dataset=dataset)
    outside = []
    for job in jobs:
        if is_procedural_source(job.recorded_source):
            continue
        try:
            resolve_scene_source(job.recorded_source, roots, recipe_scenes_root(dataset))
        except SceneError:
            outside.append(job.scene)
    if not outside:
        return
    folders = sorted({str(Path(scene).resolve().parent) for scene in outside})
    others = f" and {len(outside) - 1} other scene(s)" if len(outside) > 1 else ""
    click.echo(
        f"warning: scene {outside[0]}{others} lie(s) outside the scene roots of {out} (its "
        "folder, $SOS_BENCH_SCENES_DIR, the recipes' scenes folder): `sos-bench evaluate` "
        f"refuses them unless given --scenes-dir DIR (DIR: {' or '.join(folders)}), or move "
        "them below the episode set's folder",
        err=True,
    )


@click.command("stats")
@click.argument("episodes_file", metavar="EPISODES", type=click.Path(path_type=Path))
@click.option(
    "--plot",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also write the histograms as a PNG.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the statistics as JSON.")
@friendly_errors
def stats(episodes_file: Path, plot: Path | None, as_json: bool) -> None:
    """Counts, mean inspection vs navigation-until-visible lengths, histograms of an episode set."""
    from ..episodes import read_episodes
    from ..episodes.stats import (
        episode_statistics,
        format_statistics,
        format_tour_statistics,
        save_statistics_plot,
        tour_statistics,
    )
    from ..episodes.tour_schema import TourEpisode
    from ..errors import SosBenchError

    episodes, _ = read_episodes(episodes_file)
    if episodes and isinstance(episodes[0], TourEpisode):
        if plot:
            raise SosBenchError(f"{episodes_file}: --plot draws single-target episode sets only")
        summary = tour_statistics(episodes)
        text = format_tour_statistics(summary)
        click.echo(json.dumps(summary, indent=2, allow_nan=False) if as_json else text)
        return
    summary = episode_statistics(episodes)
    click.echo(
        json.dumps(summary, indent=2, allow_nan=False)
        if as_json
        else format_statistics(summary, episodes)
    )
    if plot:
        save_statistics_plot(episodes, plot)
        click.echo(f"wrote {plot}")


@click.command("show")
@click.argument("episodes_file", metavar="EPISODES", type=click.Path(path_type=Path))
@click.option("--episode", "episode_id", required=True, help="The episode_id to draw.")
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Output picture (.png).",
)
@click.option(
    "--video",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also (or instead) write the episode as a video (.gif, or .mp4 with "
    "ffmpeg): the first --results file's run, top-down and depth side by side.",
)
@scenes_dir_option
@click.option(
    "--results",
    "results_files",
    multiple=True,
    type=click.Path(dir_okay=False, path_type=Path),
    help="Overlay this method's trajectory (a results JSON evaluated with "
    "--trajectories; repeatable), as the paper's Fig. 4.",
)
@click.option(
    "--mode",
    type=click.Choice(Mode.values()),
    default=Mode.NCNS.value,
    show_default=True,
    help="With --results: the mode whose trajectory to draw.",
)
@friendly_errors
def show(
    episodes_file: Path,
    episode_id: str,
    out: Path | None,
    video: Path | None,
    scenes_dir: str | None,
    results_files: tuple[Path, ...],
    mode: str,
) -> None:
    """Draw one episode in the layout of the paper's Figure 3: visible cells, inspection and
    navigation paths; with --results, the trajectories of evaluated methods on top (Fig. 4);
    with --video, a video. A tour episode (several targets): every target and its visible
    cells, the shortest tour, and a ring where each run first saw each target."""
    from ..report.episode_view import load_episode_view, save_view_picture
    from ..report.video import check_video_path, write_episode_video
    from ..results import trajectory_overlays

    if out is None and video is None:
        raise click.UsageError("give --out PICTURE.png, --video VIDEO.gif|.mp4, or both")
    if video is not None:
        if not results_files:
            raise click.UsageError("--video needs --results RESULTS.json (the run to play)")
        check_video_path(video)
    view = load_episode_view(episodes_file, episode_id, scenes_dir=scenes_dir)
    overlays = trajectory_overlays(results_files, episode_id, mode)
    if out:
        save_view_picture(view, out, overlays=overlays, title=view.title)
        click.echo(f"wrote {out}")
    if video:
        click.echo(f"wrote {write_episode_video(view, overlays, video)}")
