"""`sos-bench train`: PPO (or, for the point-goal task, DAgger) training from the command line
(needs the `learn` extra; `--engine rllib`, PPO on Ray's RLlib, also the `rllib` extra)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click
from click.core import ParameterSource

from ..conditions import Conditions
from ..datasets import load_recipe
from ..learn import require_learn_extra
from ..learn.config import ALGORITHMS, DaggerConfig, TrainConfig
from ..learn.registration import TASKS, VEC_ENVS
from ..memory import MEMORY_CELLS
from ..modes import Mode
from .common import condition_options, friendly_errors

if TYPE_CHECKING:
    from ..learn.ceilings import CeilingRandomisation

ENGINES = ("sb3", "rllib")
"""`sos-bench train --engine`: stable-baselines3 (sos_bench.learn.train) or Ray's RLlib
(sos_bench.learn.rllib_engine)."""


@click.command("train")
@click.option(
    "--task",
    type=click.Choice(TASKS),
    required=True,
    help="inspection: the paper's reward (sos); pointnav: DD-PPO-style point-goal; tour: "
    "inspection tours (sos/InspectionTour-v1, tour episodes of schema v3).",
)
@click.option("--steps", type=click.IntRange(1), required=True, help="Total environment steps.")
@click.option(
    "--envs",
    type=click.IntRange(1),
    default=TrainConfig.envs,
    show_default=True,
    help="Parallel environments.",
)
@click.option("--seed", type=int, default=TrainConfig.seed, show_default=True)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Run folder: checkpoints/, logs/ (TensorBoard, CSV), learning_curve.csv, "
    "policy.pt (torch-only export).",
)
@click.option(
    "--episodes",
    type=click.Path(),
    default=None,
    help="Training episodes, a file or an episode folder (e.g. the train split: "
    "sos-bench generate --dataset sos-procedural-v1 --split train --out train.parquet).",
)
@click.option(
    "--dataset",
    default=None,
    help="Instead of --episodes: draw episodes on the fly from this dataset's "
    "--split (e.g. sos-procedural-v1; about 0.2 s of ground truth per episode).",
)
@click.option("--split", default=TrainConfig.split, show_default=True, help="Split of --dataset.")
@click.option(
    "--mode",
    type=click.Choice(Mode.values()),
    default=TrainConfig.mode,
    show_default=True,
    help="Collision mode while training (ncns: a collision ends "
    "the episode with -10, as in the paper).",
)
@click.option(
    "--depth-size",
    type=click.IntRange(36, 512),
    default=TrainConfig.depth_resolution[0],
    show_default=True,
    help="Square depth image side (px).",
)
@click.option("--resume", is_flag=True, help="Continue from the newest checkpoint in --out.")
@click.option(
    "--checkpoint-every",
    type=click.IntRange(1),
    default=TrainConfig.checkpoint_every,
    show_default=True,
)
@click.option(
    "--vec-env",
    type=click.Choice(VEC_ENVS),
    default=TrainConfig.vec_env,
    show_default=True,
    help="batched: every env stepped in one batched simulator call (one render per "
    "scene); processes: --workers processes, each stepping its share of the envs in one "
    "batched call, buffers in shared memory; dummy: one env after another; subprocess: "
    "SubprocVecEnv.",
)
@click.option("--subprocess", is_flag=True, help="Same as --vec-env subprocess.")
@click.option(
    "--workers",
    type=click.IntRange(1),
    default=TrainConfig.workers,
    show_default=True,
    help="Worker processes of --vec-env processes (at most --envs).",
)
@click.option(
    "--torch-threads",
    type=click.IntRange(1),
    default=TrainConfig.torch_threads,
    show_default=True,
    help="Torch threads while the envs are stepped.",
)
@click.option(
    "--update-threads",
    type=click.IntRange(1),
    default=None,
    help="Torch threads of the PPO update, while the envs wait [default: 2 on a machine of "
    "2 or more cores, or OMP_NUM_THREADS where set; never fewer than --torch-threads].",
)
@click.option(
    "--algorithm",
    type=click.Choice([*ALGORITHMS, "dagger"]),
    default="ppo",
    show_default=True,
    help="appo: PPO with the learner one rollout behind, updating on rollout k (on the "
    "other core) while rollout k+1 is collected with the parameters from before that update "
    "(sos_bench/learn/appo.py; --engine sb3; --vec-env processes --workers 1 keeps the "
    "envs' Python off the learner's GIL); "
    "dagger (with --task pointnav, --episodes): imitation of the navigation oracle "
    "(sos_bench/learn/dagger.py); --steps is then the number of labelled states in all.",
)
@click.option(
    "--iterations",
    type=click.IntRange(1),
    default=DaggerConfig.iterations,
    show_default=True,
    help="dagger: iterations (--steps / --iterations labelled states each).",
)
@click.option(
    "--val-episodes",
    type=click.Path(exists=True),
    default=None,
    help="dagger: val episodes whose point-goal success is measured after every "
    "iteration (best.pt: the best iteration).",
)
@click.option(
    "--val-limit",
    type=click.IntRange(1),
    default=None,
    help="dagger: val episodes per iteration, spread over --val-episodes (default: all).",
)
@click.option(
    "--fit-steps",
    type=click.IntRange(1),
    default=DaggerConfig.fit_steps,
    show_default=True,
    help="dagger: Adam steps (batch 256) per iteration on the aggregated dataset.",
)
@click.option(
    "--ceilings",
    type=click.Choice(["random", "scene"]),
    default="random",
    show_default=True,
    help="random: each episode shows its scene in a ceiling variant drawn at reset (none, "
    "2.2-3.6 m, with holes; sos_bench/learn/ceilings.py), so that the policy cannot depend "
    "on the ceiling; scene: the scenes as they are.",
)
@click.option(
    "--init",
    "init",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="Warm start a new run from an SB3 checkpoint (.zip) or a policy file (.pt, e.g. "
    "sos_bench/baselines/weights/sos.pt); ignored with --resume.",
)
@click.option(
    "--learning-rate",
    type=click.FloatRange(min=0.0, min_open=True),
    default=TrainConfig.learning_rate,
    show_default=True,
    help="PPO: Adam's learning rate (also for a resumed run, and for a warm start; e.g. 1e-4 "
    "to fine-tune a trained policy).",
)
@click.option(
    "--memory",
    "memory_cells",
    type=click.IntRange(0),
    default=TrainConfig.memory_cells,
    show_default=True,
    help="PPO: give the network an egocentric memory of N x N cells (6 m a side: remembered "
    "obstacles and visits, built from its own observations; sos_bench/memory.py), e.g. "
    f"{MEMORY_CELLS}; 0: the paper's network. A warm start from a network without memory "
    "starts acting exactly as it did.",
)
@click.option(
    "--max-action-std",
    type=click.FloatRange(min=0.0, min_open=True),
    default=None,
    help="PPO: cap the standard deviation of the policy's Gaussian at this value (every "
    "action value, before every rollout; also for a resumed run), so that training acts "
    "nearly as a deterministic evaluation does, e.g. 0.15 to fine-tune `sos`; default: "
    "learned freely.",
)
@click.option(
    "--collision-penalty",
    type=click.FloatRange(min=0.0),
    default=TrainConfig.collision_penalty,
    show_default=True,
    help="PPO: subtract this from the reward of every step that a collision cut short "
    "(neither the paper's reward nor habitat's has one; a resumed run keeps its own), "
    "e.g. 0.2 for a point-goal agent that pushes against obstacles.",
)
@click.option(
    "--engine",
    type=click.Choice(ENGINES),
    default="sb3",
    show_default=True,
    help="PPO's engine: sb3 (stable-baselines3, the envs in this process or --vec-env's); "
    "rllib (Ray's RLlib: the same network, envs, reward and options, the envs stepped by "
    "--env-runners Ray processes on a local Ray runtime or a cluster, --ray-address; "
    'needs pip install "sos-bench[rllib]"; docs/cluster.md).',
)
@click.option(
    "--env-runners",
    type=click.IntRange(0),
    default=2,
    show_default=True,
    help="rllib: env runners (Ray processes of one CPU each), each stepping --envs / N of "
    "the envs (--envs must be a multiple); 0: the envs in this process.",
)
@click.option(
    "--ray-address",
    default=None,
    metavar="ADDRESS",
    help="rllib: the Ray cluster to train on (auto, HOST:PORT or ray://HOST:10001); "
    "default: $RAY_ADDRESS, else a local Ray runtime.",
)
@condition_options
@friendly_errors
def train_command(algorithm: str, out: Path, resume: bool, **options: Any) -> None:
    """Train a policy with PPO (stable-baselines3, or RLlib with --engine rllib), or a
    point-goal policy with DAgger (--algorithm dagger), on CPU, and export it for torch-only
    use."""
    if (options["episodes"] is None) == (options["dataset"] is None):
        raise click.UsageError(
            "give --episodes FILE (pre-generated episodes) or --dataset NAME "
            "(episodes drawn on the fly from its --split)"
        )
    if options["dataset"] is not None:
        # an unknown name fails here, with "did you mean"; so does a split of the other kind
        split = load_recipe(options["dataset"]).split(options["split"])
        if (options["task"] == "tour") != bool(split.targets):
            where = f"--dataset {options['dataset']} --split {split.name}"
            raise click.UsageError(
                f"{where} holds tour episodes: train it with --task tour"
                if split.targets
                else f"{where} holds single-target episodes; --task tour needs a tour split "
                "(e.g. --dataset sos-tour-v1) or --episodes FILE of tour episodes"
            )
    memory_cells = options["memory_cells"]
    if memory_cells % 2:
        raise click.BadParameter(f"must be even, got {memory_cells}", param_hint="--memory")
    check_engine_options(algorithm, options)
    if algorithm == "dagger":
        run_dagger(out, resume, options)
        return
    require_learn_extra("sos-bench train")
    from ..learn.train import TrainingStopped, train_ppo

    try:
        if options["engine"] == "rllib":
            policy = run_rllib(out, resume, options)
        else:
            policy = train_ppo(ppo_config(options, algorithm), out, resume=resume)
    except TrainingStopped as stop:
        click.echo(
            f"\nstopped; saved {stop.path} and {Path(out) / 'policy.pt'}. Continue with "
            "the same command and --resume.",
            err=True,
        )
        sys.exit(130)
    click.echo(
        f"wrote {policy}; evaluate it with: sos-bench evaluate --policy "
        f"sos_bench.baselines.learned:LearnedPolicy --policy-arg weights={policy} ..."
    )


def check_engine_options(algorithm: str, options: dict[str, Any]) -> None:
    """UsageError for an option the chosen engine does not take."""
    source = click.get_current_context().get_parameter_source
    given = {
        name
        for name in (
            "env_runners",
            "ray_address",
            "vec_env",
            "subprocess",
            "workers",
            "update_threads",
        )
        if source(name) not in (None, ParameterSource.DEFAULT)
    }
    if options["engine"] == "rllib":
        if algorithm != "ppo":
            raise click.UsageError(f"--engine rllib trains PPO (not --algorithm {algorithm})")
        if given & {"vec_env", "subprocess", "workers"}:
            raise click.UsageError(
                "--vec-env, --workers and --subprocess are for --engine sb3; RLlib's env "
                "runners step the envs (--env-runners)"
            )
        if options["init"] is not None and Path(options["init"]).suffix != ".pt":
            raise click.UsageError(
                "--engine rllib warm-starts from a policy file (--init NAME.pt), not from a "
                "stable-baselines3 checkpoint"
            )
    elif given & {"env_runners", "ray_address"}:
        raise click.UsageError("--env-runners and --ray-address need --engine rllib")
    elif algorithm == "appo" and "update_threads" in given:
        raise click.UsageError(
            "--update-threads is for --algorithm ppo: appo's learner runs beside collection, "
            "on --torch-threads"
        )
    elif "workers" in given and options["vec_env"] != "processes":
        raise click.UsageError("--workers is for --vec-env processes")
    elif "workers" in given and options["workers"] > options["envs"]:
        raise click.UsageError(
            f"--workers {options['workers']} is more than --envs {options['envs']}"
        )


def run_rllib(out: Path, resume: bool, options: dict[str, Any]) -> Path:
    """`sos-bench train --engine rllib`: sos_bench.learn.rllib_engine.train_rllib; an env
    runner that died: its error in one line, after a checkpoint to --resume from."""
    from ..learn.rllib_engine import require_rllib_extra

    require_rllib_extra()
    from ..learn.rllib_engine import train_rllib

    return train_rllib(
        ppo_config(options),
        out,
        env_runners=options["env_runners"],
        ray_address=options["ray_address"],
        resume=resume,
    )


def _ceilings(option: str) -> CeilingRandomisation | None:
    """--ceilings: random (the training randomisation) or scene (the scenes as they are)."""
    from ..learn.ceilings import CEILING_RANDOMISATION

    return CEILING_RANDOMISATION if option == "random" else None


def ppo_config(options: dict[str, Any], algorithm: str = "ppo") -> TrainConfig:
    """The TrainConfig of `sos-bench train`'s options (those of DAgger alone are ignored) for
    ``algorithm`` (ppo or appo)."""
    size = options["depth_size"]
    return TrainConfig(
        task=options["task"],
        steps=options["steps"],
        envs=options["envs"],
        seed=options["seed"],
        episodes=options["episodes"],
        dataset=options["dataset"],
        split=options["split"],
        depth_resolution=(size, size),
        mode=options["mode"],
        checkpoint_every=options["checkpoint_every"],
        vec_env="subprocess" if options["subprocess"] else options["vec_env"],
        workers=options["workers"],
        torch_threads=options["torch_threads"],
        update_threads=options["update_threads"],
        ceilings=_ceilings(options["ceilings"]),
        init=options["init"],
        conditions=_conditions(options),
        learning_rate=options["learning_rate"],
        memory_cells=options["memory_cells"],
        max_action_std=options["max_action_std"],
        collision_penalty=options["collision_penalty"],
        algorithm=algorithm,
    )


def _conditions(options: dict[str, Any]) -> Conditions:
    return Conditions(options["visibility"], options["depth_noise"], options["actuation_noise"])


def run_dagger(out: Path, resume: bool, options: dict[str, Any]) -> None:
    """`sos-bench train --algorithm dagger`: sos_bench.learn.dagger.train_dagger."""
    if options["memory_cells"]:
        raise click.UsageError("--memory is for PPO; --algorithm dagger trains without it")
    if options["max_action_std"] is not None:
        raise click.UsageError("--max-action-std is for PPO; DAgger fits the mean")
    if options["collision_penalty"]:
        raise click.UsageError("--collision-penalty is for PPO; DAgger has no reward")
    if _conditions(options) != Conditions():
        raise click.UsageError(
            "--algorithm dagger trains under the standard conditions (no --visibility, "
            "--depth-noise or --actuation-noise)"
        )
    if options["task"] != "pointnav":
        raise click.UsageError("--algorithm dagger imitates the navigation oracle: --task pointnav")
    episodes = options["episodes"]
    if episodes is None:
        raise click.UsageError("--algorithm dagger needs --episodes FILE (not --dataset)")
    require_learn_extra("sos-bench train")
    from ..learn.dagger import describe_best, train_dagger
    from ..learn.train import TrainingStopped

    size, iterations = options["depth_size"], options["iterations"]
    config = DaggerConfig(
        iterations=iterations,
        steps_per_iteration=-(-options["steps"] // iterations),
        envs=options["envs"],
        seed=options["seed"],
        mode=options["mode"],
        depth_resolution=(size, size),
        val_limit=options["val_limit"],
        fit_steps=options["fit_steps"],
        torch_threads=options["torch_threads"],
        ceilings=_ceilings(options["ceilings"]),
    )
    try:
        policy = train_dagger(
            out,
            episodes,
            config,
            val_episodes=options["val_episodes"],
            resume=resume,
            init=options["init"],
        )
    except TrainingStopped as stop:
        click.echo(
            f"\nstopped; the last complete iteration is {stop.path}. Continue with the same "
            "command and --resume.",
            err=True,
        )
        sys.exit(130)
    click.echo(describe_best(out))
    click.echo(
        f"wrote {policy}; evaluate it with: sos-bench evaluate --policy "
        f"sos_bench.baselines.learned:DDPPOPolicy --policy-arg weights={policy} ..."
    )
