"""The `sos-bench` command line: thin click commands over the library (no logic of their own)."""

from __future__ import annotations

import functools
import json
import sys
from pathlib import Path

import click

from . import __version__
from .spec import SPEC_VERSION
from .cli_common import _friendly_errors
from .modes import Mode
from .errors import SosBenchError  # noqa: F401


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


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="sos-bench",
                      message=f"%(prog)s %(version)s (spec {SPEC_VERSION})")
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
    from .context import scene_grid
    from .summary import format_summary, scene_summary

    s = _load(scene, up, floor_height)
    summary = scene_summary(s, scene_grid(s))
    click.echo(json.dumps(summary, indent=2) if as_json else format_summary(summary))


@scenes.command("grid")
@scene_options
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Output .npz with arrays free, occupied, resolution, origin.")
@_friendly_errors
def scenes_grid(scene, up, floor_height, out):
    """Write the occupancy grid of SCENE as .npz (free, occupied, resolution, origin)."""
    from .context import scene_grid

    grid = scene_grid(_load(scene, up, floor_height))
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
    from .context import scene_grid
    from .plots import save_grid_picture

    s = _load(scene, up, floor_height)
    grid = scene_grid(s)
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


def executor_options(fn):
    """--executor, --ray-address and --no-cache (generate and evaluate)."""
    fn = click.option("--no-cache", is_flag=True,
                      help="Do not use the derived-data cache (grids; $SOS_BENCH_CACHE or "
                           "~/.cache/sos-bench); SOS_BENCH_NO_CACHE=1 does the same. The cache "
                           "never changes the output.")(fn)
    fn = click.option("--ray-address", default=None, metavar="ADDRESS",
                      help="With --executor ray: the cluster to use (auto, HOST:PORT or "
                           "ray://HOST:10001); default: a local Ray runtime with --workers "
                           "CPUs. See docs/cluster.md.")(fn)
    fn = click.option("--executor", type=click.Choice(["local", "ray"]), default="local",
                      show_default=True,
                      help="Where the per-scene work runs: local processes, or Ray tasks "
                           '(pip install "sos-bench[ray]"). Does not change the output.')(fn)
    return fn


@main.command()
@click.option("--scene", "scene_args", multiple=True, metavar="SCENE",
              help="A scene to sample in (repeatable). Either --scene or --dataset.")
@click.option("--dataset", default=None, help="A dataset recipe name, e.g. sos-procedural-v1.")
@click.option("--split", default=None, help="With --dataset: the split (train, val, test). "
              "With --scene: the split name to record (default: custom).")
@click.option("--episodes-per-scene", type=click.IntRange(1), default=None,
              help="Episodes per scene (default: the recipe's, or 10).")
@click.option("--seed", type=int, default=None, help="Root seed (default: the recipe's, or 0).")
@click.option("--out", type=click.Path(path_type=Path), required=True,
              help="Output: FILE.parquet for one Parquet file, any other name for a folder of "
                   "one Parquet file per scene (a dataset for pyarrow, pandas, polars, duckdb); "
                   "written atomically.")
@click.option("--workers", type=click.IntRange(1), default=None,
              help="Processes across scenes (default: all cores; with --executor ray, the "
                   "local Ray runtime's CPUs). Does not change the output.")
@click.option("--scenes-dir", type=click.Path(file_okay=False), default=None,
              help="With --dataset: the folder holding the recipe's file scenes.")
@click.option("--min-distance", type=float, default=3.5, show_default=True,
              help="Smallest floor-plane distance S-T (m).")
@click.option("--max-distance", type=float, default=4.5, show_default=True,
              help="Largest floor-plane distance S-T (m).")
@click.option("--min-ratio", type=float, default=1.1, show_default=True,
              help="Smallest geodesic / Euclidean ratio.")
@click.option("--max-ratio", type=float, default=1.5, show_default=True,
              help="Largest geodesic / Euclidean ratio.")
@click.option("--min-island-area", type=float, default=1.0, show_default=True,
              help="Islands of navigable space smaller than this (m^2) are not sampled.")
@click.option("--max-attempts", type=click.IntRange(1), default=20000, show_default=True,
              help="Attempts per episode before a scene is declared unable to give one.")
@click.option("--up", type=click.Choice(["y", "z"]), default=None,
              help="Mesh scenes: the up axis (default: detected).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@executor_options
@_friendly_errors
def generate(scene_args, dataset, split, episodes_per_scene, seed, out, workers, scenes_dir,
             min_distance, max_distance, min_ratio, max_ratio, min_island_area, max_attempts,
             up, quiet, executor, ray_address, no_cache):
    """Sample start/target episodes with ground truth and write them as Parquet (schema v1).

    Rerunning the same command after an interruption reuses the finished scenes; the same
    arguments give the same bytes whatever the number of workers or the executor.
    """
    from .cache import CacheSettings
    from .datasets import load_recipe
    from .episodes.generate import generate_episode_set, scene_jobs
    from .episodes.sampling import SamplingParameters
    from .executors import make_executor

    if bool(scene_args) == bool(dataset):
        raise click.UsageError("give either --scene SCENE (repeatable) or --dataset NAME")
    info = {}
    if dataset:
        if not split:
            raise click.UsageError("--dataset needs --split (e.g. --split test)")
        recipe_split = load_recipe(dataset).split(split, scenes_dir)
        scene_list = list(recipe_split.scenes)
        sources = list(recipe_split.sources)  # recorded: portable, not this machine's paths
        episodes_per_scene = episodes_per_scene or recipe_split.episodes_per_scene
        seed = recipe_split.seed if seed is None else seed
        info = {"dataset": dataset}
    else:
        scene_list, sources = list(scene_args), None
        split = split or "custom"
        episodes_per_scene = episodes_per_scene or 10
        seed = 0 if seed is None else seed
    try:
        params = SamplingParameters(min_distance=min_distance, max_distance=max_distance,
                                    min_ratio=min_ratio, max_ratio=max_ratio,
                                    min_island_area=min_island_area, max_attempts=max_attempts)
    except ValueError as err:
        raise click.UsageError(str(err)) from None
    info.update({"split": split, "seed": seed})
    jobs = scene_jobs(scene_list, episodes_per_scene, seed, split, params, up=up,
                      sources=sources)
    with make_executor(executor, workers=workers, ray_address=ray_address) as runner:
        report = generate_episode_set(jobs, out, executor=runner, generator_info=info,
                                      cache=CacheSettings.from_env(disable=no_cache),
                                      progress=not quiet)
    click.echo(f"wrote {out}: {report.episodes} episodes from {report.scenes} scene(s)"
               + (f" ({report.reused_scenes} reused from an earlier run)"
                  if report.reused_scenes else ""))
    click.echo("rejections: " + ", ".join(f"{k} {v}" for k, v in report.rejections.items()))


@main.command()
@click.argument("episodes_file", metavar="EPISODES", type=click.Path(path_type=Path))
@click.option("--plot", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write the histograms as a PNG.")
@click.option("--json", "as_json", is_flag=True, help="Print the statistics as JSON.")
@_friendly_errors
def stats(episodes_file, plot, as_json):
    """Counts, mean inspection vs navigation-until-visible lengths, histograms of an episode set."""
    from .episodes import read_episodes
    from .episodes.stats import episode_statistics, format_statistics, save_statistics_plot

    episodes, _ = read_episodes(episodes_file)
    summary = episode_statistics(episodes)
    click.echo(json.dumps(summary, indent=2) if as_json else format_statistics(summary, episodes))
    if plot:
        save_statistics_plot(episodes, plot)
        click.echo(f"wrote {plot}")


def _trajectory_overlays(results_files, episode_id, mode) -> dict:
    """{label: xy [K, 2]} of the given results files' trajectories of one episode and mode."""
    from .errors import SosBenchError
    from .results import Results

    overlays = {}
    for path in results_files:
        res = Results.load(path)
        trajs = res.trajectories()
        row = res.row(episode_id, mode)
        if (episode_id, mode) not in trajs or row is None:
            raise SosBenchError(f"{path}: no trajectory for episode {episode_id!r} in mode {mode}")
        label = f"{res.method_name} ({row['outcome']}, {row['path_length']:.2f} m)"
        overlays[label] = trajs[(episode_id, mode)][:, :2]
    return overlays


@main.command()
@click.argument("episodes_file", metavar="EPISODES", type=click.Path(path_type=Path))
@click.option("--episode", "episode_id", required=True, help="The episode_id to draw.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Output picture (.png).")
@click.option("--scenes-dir", type=click.Path(file_okay=False), default=None,
              help="Where to find file scenes that moved since generation.")
@click.option("--results", "results_files", multiple=True,
              type=click.Path(dir_okay=False, path_type=Path),
              help="Overlay this method's trajectory (a results JSON evaluated with "
                   "--trajectories; repeatable), as the paper's Fig. 4.")
@click.option("--mode", type=click.Choice(Mode.values()), default=Mode.NCNS.value,
              show_default=True, help="With --results: the mode whose trajectory to draw.")
@_friendly_errors
def show(episodes_file, episode_id, out, scenes_dir, results_files, mode):
    """Draw one episode in the layout of the paper's Figure 3: visible cells, inspection and navigation paths;
    with --results, the trajectories of evaluated methods on top (Fig. 4)."""
    from .context import SceneContext
    from .episodes import read_episodes
    from .episodes.resolve import load_episode_scene
    from .errors import SosBenchError, did_you_mean
    from .plots import save_episode_picture
    from .visibility import candidate_set

    episodes, meta = read_episodes(episodes_file)
    by_id = {e.episode_id: e for e in episodes}
    if episode_id not in by_id:
        raise SosBenchError(f"{episodes_file}: no episode {episode_id!r}."
                            + did_you_mean(episode_id, by_id))
    ep = by_id[episode_id]
    scene = load_episode_scene(meta, ep.scene_id, scenes_dir=scenes_dir)
    context = SceneContext.from_scene(scene, meta.spec)
    goal_set = candidate_set(context.grid, context.caster, ep.target_position, meta.spec)
    overlays = _trajectory_overlays(results_files, episode_id, mode)
    save_episode_picture(context.grid, ep, goal_set, out, trajectories=overlays, title=(
        f"{ep.episode_id}: inspection {ep.inspection_path_length:.2f} m, navigation until "
        f"visible {ep.navigation_visible_length:.2f} m"))
    click.echo(f"wrote {out}")


def _episodes_path(episodes, dataset, split) -> Path:
    from .datasets import load_recipe
    from .errors import DatasetError

    if bool(episodes) == bool(dataset):
        raise click.UsageError("give either --episodes FILE.parquet or --dataset NAME --split SPLIT")
    if episodes:
        return Path(episodes)
    if not split:
        raise click.UsageError("--dataset needs --split (e.g. --split test)")
    path = load_recipe(dataset).split(split).committed_path
    if not path.exists():
        raise DatasetError(f"dataset {dataset!r} split {split!r} has no committed episode file "
                           f"({path}); generate it with: sos-bench generate --dataset {dataset} "
                           f"--split {split} --out FILE.parquet, then pass --episodes FILE.parquet")
    return path


@main.command()
@click.option("--policy", required=True, metavar="P",
              help="module.path:ClassName, path/to/file.py:ClassName, or an alias: random, "
                   "obstacle-avoider, oracle-inspection, oracle-navigation.")
@click.option("--policy-arg", "policy_args", multiple=True, metavar="KEY=VALUE",
              help="Constructor argument (repeatable); VALUE is parsed as JSON when it can be.")
@click.option("--episodes", type=click.Path(), default=None,
              help="An episode file (Parquet, schema v1) or an episode folder (one file per "
                   "scene, as generate writes for an --out without .parquet).")
@click.option("--dataset", default=None, help="A dataset name (its committed split is used).")
@click.option("--split", default=None, help="With --dataset: the split.")
@click.option("--mode", "mode", type=click.Choice([*Mode.values(), "all"]), default="all",
              show_default=True, help="Collision mode: cs (collisions, sliding), cns (collisions, "
                                      "no sliding), ncns (a collision ends the episode), or all.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seeds the policy (per episode) and the bootstrap CIs.")
@click.option("--workers", type=click.IntRange(1), default=None,
              help="Processes across scenes (default: all cores; with --executor ray, the "
                   "local Ray runtime's CPUs). Does not change the results.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Results JSON (e.g. results/NAME.json).")
@click.option("--trajectories", is_flag=True,
              help="Also write every trajectory to <out stem>.trajectories.parquet.")
@click.option("--step-timeout", type=float, default=None,
              help="Seconds a policy may take for one act() before the run stops.")
@click.option("--max-steps", type=click.IntRange(1), default=100, show_default=True)
@click.option("--max-episodes-per-scene", type=click.IntRange(1), default=None,
              help="Only the first N episodes of each scene (a quick look; such results do not "
                   "share a leaderboard with full runs).")
@click.option("--scenes-dir", type=click.Path(file_okay=False), default=None,
              help="Where to find file scenes that moved since generation.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@executor_options
@_friendly_errors
def evaluate(policy, policy_args, episodes, dataset, split, mode, seed, workers, out,
             trajectories, step_timeout, max_steps, max_episodes_per_scene, scenes_dir, quiet,
             executor, ray_address, no_cache):
    """Score a policy on an episode set: SR, SPL, SoftSPL and collisions with 95 % CIs.

    Rerunning the same command after an interruption skips the finished episodes; the same
    seed gives the same results whatever the number of workers or the executor.
    """
    from .cache import CacheSettings
    from .evaluate import MODES, EvaluationRequest, evaluate as run_evaluation
    from .executors import make_executor
    from .policies import parse_policy_args

    request = EvaluationRequest(policy=policy, policy_args=parse_policy_args(policy_args),
                                episodes=_episodes_path(episodes, dataset, split),
                                modes=MODES if mode == "all" else (mode,), seed=seed,
                                trajectories=trajectories, step_timeout=step_timeout,
                                max_steps=max_steps, scenes_dir=scenes_dir,
                                max_episodes_per_scene=max_episodes_per_scene,
                                cache=CacheSettings.from_env(disable=no_cache))
    with make_executor(executor, workers=workers, ray_address=ray_address) as runner:
        results = run_evaluation(request, out, executor=runner, progress=not quiet)
    click.echo(f"wrote {out}: {results['episodes_evaluated']} episodes, policy "
               f"{results['policy']['name']}" + (" (privileged)" if results["privileged"] else ""))
    for m, agg in results["modes"].items():
        click.echo(f"  {m:5s} SR {100 * agg['sr']['mean']:5.1f} % [{100 * agg['sr']['ci_low']:.1f}, "
                   f"{100 * agg['sr']['ci_high']:.1f}]  SPL {agg['spl']['mean']:.3f} "
                   f"[{agg['spl']['ci_low']:.3f}, {agg['spl']['ci_high']:.3f}]  "
                   f"collisions {agg['collisions']['mean']:.2f}")


@main.command()
@click.argument("results_files", nargs=-1, required=True, metavar="RESULTS.json...",
                type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the markdown table here (default: print it).")
@click.option("--check", is_flag=True,
              help="Fail (exit 1) when --out does not match the table built from the results.")
@_friendly_errors
def leaderboard(results_files, out, check):
    """Build the leaderboard table (the paper's Table I layout, with CIs) from results files."""
    from .leaderboard import check_leaderboard, leaderboard_markdown, write_leaderboard
    from .results import load_results

    if check:
        if out is None:
            raise click.UsageError("--check needs --out (the committed table)")
        if not check_leaderboard(out, results_files):
            click.echo(f"{out} does not match its results; rebuild it with: sos-bench "
                       f"leaderboard {' '.join(map(str, results_files))} --out {out}", err=True)
            sys.exit(1)
        click.echo(f"{out} matches its {len(results_files)} results file(s)")
        return
    if out:
        write_leaderboard(out, results_files)
        click.echo(f"wrote {out}")
    else:
        click.echo(leaderboard_markdown(load_results(results_files)))


@main.group()
def cache():
    """The derived-data cache (occupancy grids): $SOS_BENCH_CACHE, else ~/.cache/sos-bench."""


@cache.command("info")
@click.option("--json", "as_json", is_flag=True, help="Print path, entries and bytes as JSON.")
@_friendly_errors
def cache_info(as_json):
    """Print the cache folder, its number of entries and their size."""
    from .cache import cache_info as info

    summary = info()
    if as_json:
        click.echo(json.dumps(summary, indent=2))
        return
    click.echo(f"path: {summary['path']}\nentries: {summary['entries']}\n"
               f"size: {summary['bytes'] / 1e6:.1f} MB"
               + ("" if summary["enabled"] else "\n(disabled by SOS_BENCH_NO_CACHE)"))


@cache.command("clear")
@_friendly_errors
def cache_clear():
    """Delete every cache entry (results never depend on the cache)."""
    from .cache import clear_cache

    removed = clear_cache()
    click.echo(f"removed {removed['entries']} entries ({removed['bytes'] / 1e6:.1f} MB) from "
               f"{removed['path']}")


DEMO_POLICIES = ("random", "obstacle-avoider", "oracle-navigation", "oracle-inspection")


@main.command()
@click.option("--seed", type=int, default=0, show_default=True, help="Procedural scene seed.")
@click.option("--episodes-per-scene", type=click.IntRange(1), default=3, show_default=True,
              help="Episodes of each test scene to evaluate the baselines on.")
@click.option("--workers", type=click.IntRange(1), default=None,
              help="Processes (default: all cores).")
@click.option("--out-dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("out/demo"), show_default=True)
@_friendly_errors
def demo(seed, episodes_per_scene, workers, out_dir):
    """The main job on the embedded default, end to end: a procedural apartment (summary and
    picture), the sos-procedural-v1 test split (reused, or generated when missing), the
    baselines evaluated in all modes, the leaderboard, and a picture of one episode."""
    from .context import SceneContext, scene_grid
    from .datasets import load_recipe
    from .episodes import read_episodes
    from .episodes.generate import generate_episode_set, scene_jobs
    from .episodes.resolve import load_episode_scene
    from .episodes.sampling import SamplingParameters
    from .evaluate import MODES, EvaluationRequest, evaluate as run_evaluation
    from .leaderboard import leaderboard_markdown
    from .plots import save_episode_picture, save_grid_picture
    from .summary import format_summary, scene_summary
    from .visibility import candidate_set

    out_dir.mkdir(parents=True, exist_ok=True)
    s = _load(f"procedural:{seed}", None, None)
    grid = scene_grid(s)
    click.echo(format_summary(scene_summary(s, grid)))
    picture = out_dir / f"{s.scene_id}.png"
    save_grid_picture(grid, picture, title=f"{s.scene_id} (top-down)")
    click.echo(f"wrote {picture}\n")

    split = load_recipe("sos-procedural-v1").split("test")
    episodes_file = split.committed_path
    if episodes_file.exists():
        click.echo(f"reusing the committed test split {episodes_file}")
    else:
        episodes_file = out_dir / "sos-procedural-v1-test.parquet"
        click.echo(f"generating the test split into {episodes_file}")
        jobs = scene_jobs(list(split.scenes), split.episodes_per_scene, split.seed, "test",
                          SamplingParameters())
        generate_episode_set(jobs, episodes_file, workers=workers,
                             generator_info={"dataset": "sos-procedural-v1", "split": "test",
                                             "seed": split.seed})
    results = []
    for policy in DEMO_POLICIES:
        click.echo(f"evaluating {policy} on {episodes_per_scene} episode(s) per scene, all modes")
        request = EvaluationRequest(policy=policy, policy_args={}, episodes=episodes_file,
                                    modes=MODES, seed=0, trajectories=True,
                                    max_episodes_per_scene=episodes_per_scene)
        results.append(run_evaluation(request, out_dir / "results" / f"{policy}.json",
                                      workers=workers, progress=False))
    markdown = leaderboard_markdown(results)
    (out_dir / "leaderboard.md").write_text(markdown)
    click.echo("\n" + markdown)
    click.echo(f"wrote {out_dir / 'leaderboard.md'} (the full-split table is "
               "leaderboards/sos-procedural-v1-test.md)")

    episodes, meta = read_episodes(episodes_file)
    ep = episodes[0]
    scene = load_episode_scene(meta, ep.scene_id)
    context = SceneContext.from_scene(scene, meta.spec)
    goal_set = candidate_set(context.grid, context.caster, ep.target_position, meta.spec)
    overlays = _trajectory_overlays([out_dir / "results" / f"{p}.json" for p in
                                     ("obstacle-avoider", "oracle-navigation")],
                                    ep.episode_id, Mode.NCNS.value)
    ep_picture = out_dir / "episode.png"
    save_episode_picture(context.grid, ep, goal_set, ep_picture, trajectories=overlays)
    click.echo(f"wrote {ep_picture}")


def _register_extra_commands() -> None:
    from .cli_interop import export_command, import_command
    from .cli_learn import train_command

    for command in (train_command, export_command, import_command):
        main.add_command(command)


_register_extra_commands()

if __name__ == "__main__":
    main()
