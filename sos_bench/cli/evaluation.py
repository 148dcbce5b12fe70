"""`sos-bench evaluate` and `leaderboard`: score a policy on an episode set, tabulate results."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..modes import Mode
from ..policies import ALIASES
from .common import (
    condition_options,
    episodes_path,
    executor_options,
    friendly_errors,
    results_files_argument,
    scenes_dir_option,
)


@click.command("evaluate")
@click.option(
    "--policy",
    required=True,
    metavar="P",
    help="module.path:ClassName, path/to/file.py:ClassName, or an alias: "
    + ", ".join(ALIASES)
    + " (the learned ones need the learn extra).",
)
@click.option(
    "--policy-arg",
    "policy_args",
    multiple=True,
    metavar="KEY=VALUE",
    help="Constructor argument (repeatable); VALUE is parsed as JSON when it can be.",
)
@click.option(
    "--episodes",
    type=click.Path(),
    default=None,
    help="An episode file (Parquet, schema v1) or an episode folder (one file per "
    "scene, as generate writes for an --out without .parquet).",
)
@click.option("--dataset", default=None, help="A dataset name (its committed split is used).")
@click.option("--split", default=None, help="With --dataset: the split.")
@click.option(
    "--mode",
    "mode",
    type=click.Choice([*Mode.values(), "all"]),
    default="all",
    show_default=True,
    help="Collision mode: cs (collisions, sliding), cns (collisions, "
    "no sliding), ncns (a collision ends the episode), or all.",
)
@click.option(
    "--seed",
    type=int,
    default=0,
    show_default=True,
    help="Seeds the policy (per episode) and the bootstrap CIs.",
)
@click.option(
    "--workers",
    type=click.IntRange(1),
    default=None,
    help="Processes across scenes (default: all cores; with --executor ray, the "
    "local Ray runtime's CPUs). Does not change the results.",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Results JSON (e.g. results/NAME.json).",
)
@click.option(
    "--trajectories",
    is_flag=True,
    help="Also write every trajectory to <out stem>.trajectories.parquet.",
)
@click.option(
    "--step-timeout",
    type=click.FloatRange(min=0, max=1e9),
    default=None,
    help="Seconds a policy may take for one reset(), act() or act_batch() before the "
    "run stops (default: 60, evaluate.DEFAULT_STEP_TIMEOUT); 0: no limit.",
)
@click.option("--max-steps", type=click.IntRange(1), default=100, show_default=True)
@click.option(
    "--max-episodes-per-scene",
    type=click.IntRange(1),
    default=None,
    help="Only the first N episodes of each scene (a quick look; such results do not "
    "share a leaderboard with full runs).",
)
@scenes_dir_option
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option(
    "--restart",
    is_flag=True,
    help="Discard the finished episodes that an earlier run left under <out>.parts/ "
    "(this command's or another's) instead of resuming them.",
)
@condition_options
@executor_options
@friendly_errors
def evaluate(
    policy: str,
    policy_args: tuple[str, ...],
    episodes: str | None,
    dataset: str | None,
    split: str | None,
    mode: str,
    seed: int,
    workers: int | None,
    out: Path,
    trajectories: bool,
    step_timeout: float | None,
    max_steps: int,
    max_episodes_per_scene: int | None,
    scenes_dir: str | None,
    quiet: bool,
    restart: bool,
    visibility: str,
    depth_noise: str,
    actuation_noise: str,
    executor: str,
    ray_address: str | None,
    no_cache: bool,
) -> None:
    """Score a policy on an episode set: SR, SPL, SoftSPL and collisions with 95 % CIs (a tour
    set: SR, tour SPL, progress, PPL, order regret and collisions).

    Rerunning the same command after an interruption skips the finished episodes (--restart
    discards them); the same seed gives the same results whatever the number of workers or
    the executor.
    """
    from ..cache import CacheSettings
    from ..conditions import Conditions
    from ..evaluate import ALL_MODES, DEFAULT_STEP_TIMEOUT, EvaluationRequest
    from ..evaluate import evaluate as run_evaluation
    from ..executors import make_executor
    from ..grid import quiet_grids
    from ..policies import parse_policy_args

    if step_timeout is None:
        step_timeout = DEFAULT_STEP_TIMEOUT
    request = EvaluationRequest(
        policy=policy,
        policy_args=parse_policy_args(policy_args),
        episodes=episodes_path(episodes, dataset, split),
        modes=ALL_MODES if mode == "all" else (mode,),
        seed=seed,
        trajectories=trajectories,
        step_timeout=step_timeout,
        max_steps=max_steps,
        scenes_dir=scenes_dir,
        max_episodes_per_scene=max_episodes_per_scene,
        cache=CacheSettings.from_env(disable=no_cache),
        conditions=Conditions(visibility, depth_noise, actuation_noise),
    )
    with (
        quiet_grids(quiet),
        make_executor(executor, workers=workers, ray_address=ray_address) as runner,
    ):
        results = run_evaluation(request, out, executor=runner, progress=not quiet, restart=restart)
    click.echo(
        f"wrote {out}: {results['episodes_evaluated']} episodes, policy "
        f"{results['policy']['name']}" + (" (privileged)" if results["privileged"] else "")
    )
    for line in summary_lines(results):
        click.echo(line)


_TOUR_SUMMARY_LABELS = {"progress": "progress", "ppl": "PPL", "order_regret": "order regret"}
"""The statistics of a tour set's second summary line (metrics.TOUR_METRICS keys), labelled."""


def _statistic(label: str, block: dict, decimals: int) -> str:
    """``label mean [ci_low, ci_high]``, or ``label n/a`` for a statistic of no episodes."""
    if block["mean"] is None:
        return f"{label} n/a"
    low, high = (
        "n/a" if block[k] is None else f"{block[k]:.{decimals}f}" for k in ("ci_low", "ci_high")
    )
    return f"{label} {block['mean']:.{decimals}f} [{low}, {high}]"


def summary_lines(results: dict) -> list[str]:
    """What `evaluate` prints per mode after the run: SR and SPL with their 95 % CIs and the
    mean collisions. For a tour set (results schema ``TOUR_RESULTS_SCHEMA_VERSION``) the SPL is
    the tour SPL, and a second line gives progress, PPL and order regret with their CIs (order
    regret, a mean over the successful episodes, is n/a when none succeeded)."""
    from ..metrics import TOUR_METRICS
    from ..results import TOUR_RESULTS_SCHEMA_VERSION

    tours = results.get("results_schema_version") == TOUR_RESULTS_SCHEMA_VERSION
    lines = []
    for m, agg in results["modes"].items():
        spl = agg["tour_spl"] if tours else agg["spl"]
        lines.append(
            f"  {m:5s} SR {100 * agg['sr']['mean']:5.1f} % [{100 * agg['sr']['ci_low']:.1f}, "
            f"{100 * agg['sr']['ci_high']:.1f}]  {'tour SPL' if tours else 'SPL'} "
            f"{spl['mean']:.3f} [{spl['ci_low']:.3f}, {spl['ci_high']:.3f}]  "
            f"collisions {agg['collisions']['mean']:.2f}"
        )
        if tours:
            lines.append(
                " " * 8
                + "  ".join(
                    _statistic(_TOUR_SUMMARY_LABELS[metric.key], agg[metric.key], metric.decimals)
                    for metric in TOUR_METRICS
                    if metric.key in _TOUR_SUMMARY_LABELS
                )
            )
    return lines


@click.command("leaderboard")
@results_files_argument
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write the markdown table here (default: print it).",
)
@click.option(
    "--check",
    is_flag=True,
    help="Fail (exit 1) when --out does not match the table built from the results.",
)
@click.option(
    "--separate-tables",
    is_flag=True,
    help="Results of different settings (episode set, max steps, spec, schema) get "
    "a table each instead of being refused.",
)
@click.option(
    "--per-scene",
    is_flag=True,
    help="SR and SPL of every scene instead: a row per scene, a column per method, "
    "a table per mode and metric.",
)
@friendly_errors
def leaderboard(
    results_files: tuple[Path, ...],
    out: Path | None,
    check: bool,
    separate_tables: bool,
    per_scene: bool,
) -> None:
    """Build the leaderboard table (the paper's Table I layout, with CIs) from results files.

    Every number printed is recomputed from the files' per-episode rows; a file whose stored
    numbers differ from its rows is refused, naming the field."""
    from ..leaderboard import check_leaderboard, leaderboard_of_files, write_leaderboard

    if per_scene and separate_tables:
        raise click.UsageError("--per-scene and --separate-tables do not go together")
    how = {"separate_tables": separate_tables, "per_scene": per_scene}
    if check:
        if out is None:
            raise click.UsageError("--check needs --out (the committed table)")
        if not check_leaderboard(out, results_files, **how):
            flag = " --per-scene" if per_scene else ""
            click.echo(
                f"{out} does not match its results; rebuild it with: sos-bench "
                f"leaderboard {' '.join(map(str, results_files))}{flag} --out {out}",
                err=True,
            )
            sys.exit(1)
        click.echo(f"{out} matches its {len(results_files)} results file(s)")
        return
    if out:
        write_leaderboard(out, results_files, **how)
        click.echo(f"wrote {out}")
    else:
        click.echo(leaderboard_of_files(results_files, **how))


@click.command("verify")
@click.argument("file", metavar="RESULTS.json|EPISODES", type=click.Path(path_type=Path))
@click.option(
    "--episodes",
    type=click.Path(path_type=Path),
    default=None,
    help="With RESULTS.json: the episode file it was evaluated on, when not at its recorded "
    "path nor a committed split (matched by sha256).",
)
@click.option(
    "--sample",
    type=click.FloatRange(min=0, max=1, min_open=True),
    default=1.0,
    show_default=True,
    metavar="F",
    help="Recompute a seeded sample of this fraction of the episodes (all their modes).",
)
@click.option(
    "--sample-seed", type=int, default=0, show_default=True, help="Seeds the --sample draw."
)
@scenes_dir_option
@click.option("--quiet", is_flag=True, help="No progress bar.")
@friendly_errors
def verify(
    file: Path,
    episodes: Path | None,
    sample: float,
    sample_seed: int,
    scenes_dir: str | None,
    quiet: bool,
) -> None:
    """Recompute what a file claims and compare it exactly.

    RESULTS.json: re-run the recorded policy (name, arguments, seed, max steps, conditions) on
    the recorded episodes and compare every row field by field. EPISODES (a file or folder):
    recompute every episode's ground truth from its start and target. Exit 0 when all match;
    1 with the first mismatching episode and field otherwise."""
    from ..verify import is_results_path, verify_episode_file, verify_results_file

    if is_results_path(file):
        outcome = verify_results_file(
            file,
            episodes=episodes,
            sample=sample,
            sample_seed=sample_seed,
            scenes_dir=scenes_dir,
            progress=not quiet,
        )
    else:
        if episodes is not None:
            raise click.UsageError("--episodes goes with a RESULTS.json file")
        outcome = verify_episode_file(
            file, sample=sample, sample_seed=sample_seed, scenes_dir=scenes_dir, progress=not quiet
        )
    for note in outcome.notes:
        click.echo(f"note: {note}", err=True)
    if not outcome.ok:
        click.echo(f"mismatch: {outcome.summary()}", err=True)
        sys.exit(1)
    click.echo(outcome.summary())
