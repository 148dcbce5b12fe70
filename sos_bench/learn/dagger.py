"""DAgger: the point-goal baseline (``ddppo``) trained by imitation of the navigation oracle.

Ross et al.'s DAgger on the point-goal env (``sos/PointNav-v1``): each iteration rolls out a
mixture of the expert and the current student in many envs at once (one batched simulator call
per step, sos_bench.batchsim, as SosVecEnv does), labels every visited state with the expert's
action for that state, adds the labelled states to the aggregated dataset, and fits the
student (the PolicyNetwork of sos_bench.learn.network, which ``ddppo`` loads) on all of it by
supervised learning. Iteration i executes the expert's action with probability
``beta_decay ** i`` at each step (iteration 0: the expert alone, i.e. behaviour cloning), the
student's (a sample of its Gaussian, as `ddppo` acts; the mean with ``sampled=False``) otherwise.

The expert is ``ReplanningExpert`` (sos_bench.learn.expert): NavigationOracle from the
current state, with tolerances that make its labels learnable; the envs are stepped together
and the val probe is ``pointgoal_success`` (sos_bench.learn.lockstep).

The fit: Adam on the squared error of the Gaussian's mean to the label (every value; with
``masked_loss`` u2, the distance, on forward labels only and u3, the angle, on turn labels only,
the value the simulator reads); then the log standard deviations are set to their
maximum-likelihood value for that mean, log of the root-mean-square residual of each value.

Run folder: ``config.json`` (the arguments; episode files by name and sha256),
``dataset/iter_NNN.npz`` (the states labelled in iteration NNN: depth as uint8 of
depth / max_depth, the other observation values as float32, the expert's action),
``policies/iter_NNN.pt`` (the student after iteration NNN, a PolicyNetwork file),
``learning_curve.csv`` (per iteration: beta, samples, the rollouts' and the val episodes'
point-goal success), ``policy.pt`` (the last iteration) and ``best.pt`` (the iteration with the
highest val point-goal success, the first on ties). Everything is seeded from the seed and the
iteration (numpy SeedSequence, a torch Generator): a run resumed after iteration k writes the
same dataset shards and weights as one that was not stopped. SIGTERM or Ctrl-C stops a run
(TrainingStopped); the unfinished iteration is redone on ``resume``.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import json
import math
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import SosBenchError
from ..executors import RunLock
from ..io_utils import file_sha256
from ..modes import Outcome
from .ceilings import CeilingRandomisation
from .config import DaggerConfig, portable_source
from .expert import ReplanningExpert
from .lockstep import (
    OBSERVATION_ARRAYS,
    acting_student,
    batch_arrays,
    depth_limit,
    pointgoal_success,
    spread_indices,
    start_episodes,
    step_envs,
    student_actions,
)
from .network import PolicyNetwork
from .train import TrainingStopped, sigterm_stops_training

if TYPE_CHECKING:
    import torch

    from .envs import SosEnv

DEPTH_LEVELS = 255
"""Depth is stored as round(depth / max_depth * DEPTH_LEVELS), uint8 (at most 2 cm off at 10 m)."""
CURVE_COLUMNS = (
    "iteration",
    "beta",
    "samples",
    "total_samples",
    "rollout_episodes",
    "rollout_pointgoal_success",
    "val_episodes",
    "val_pointgoal_success",
    "fit_loss",
    "log_std",
    "rollout_s",
    "fit_s",
    "val_s",
)


class DaggerError(SosBenchError):
    """A DAgger run cannot go on as asked."""


def make_expert(env: SosEnv, config: DaggerConfig) -> ReplanningExpert:
    sim = env.current_sim
    return ReplanningExpert(
        sim.context.grid,
        sim.episode,
        env.target_distance_field,
        heading_tolerance=config.heading_tolerance,
        waypoint_reach=config.waypoint_reach,
    )


@dataclass(frozen=True)
class Rollouts:
    """The states labelled in one iteration (arrays as in a dataset shard) and their episodes."""

    arrays: dict[str, np.ndarray]
    episodes: int
    """Episodes that ended during the rollouts."""
    successes: int


def collect(
    envs: Sequence[SosEnv],
    network: PolicyNetwork,
    config: DaggerConfig,
    beta: float,
    rng: np.random.Generator,
    steps: int,
) -> Rollouts:
    """Roll out the beta-mixture of expert and student for ceil(steps / len(envs)) steps of
    every env (episodes drawn from rng), labelling every state with the expert's action."""
    n_episodes = envs[0].episode_count
    max_depth = depth_limit(envs[0])

    def draw(n: int) -> tuple[np.ndarray, np.ndarray]:
        return rng.integers(n_episodes, size=n), rng.integers(2**31, size=n)

    observations = start_episodes(envs, *draw(len(envs)))
    experts = [make_expert(env, config) for env in envs]
    records: dict[str, list[np.ndarray]] = {key: [] for key in (*OBSERVATION_ARRAYS, "action")}
    ended = successes = 0
    for _ in range(-(-steps // len(envs))):
        labels = np.stack(
            [expert.act(env.current_sim.pose) for env, expert in zip(envs, experts, strict=True)]
        )
        arrays = batch_arrays(observations)
        for key in OBSERVATION_ARRAYS:
            records[key].append(arrays[key])
        records["action"].append(labels.astype(np.float32))
        use_expert = rng.random(len(envs)) < beta
        actions = labels.copy()
        if not use_expert.all():  # the student acts for all envs: one batch shape, fast
            student = student_actions(network, observations, rng if config.sampled else None)
            actions[~use_expert] = student[~use_expert]
        observations = step_envs(envs, actions)
        done = [k for k, env in enumerate(envs) if env.current_sim.done]
        for k in done:
            ended += 1
            successes += int(envs[k].current_sim.outcome is Outcome.SUCCESS)
        if done:
            fresh = start_episodes([envs[k] for k in done], *draw(len(done)))
            for k, obs in zip(done, fresh, strict=True):
                observations[k] = obs
                experts[k] = make_expert(envs[k], config)
    stacked = {key: np.concatenate(values) for key, values in records.items()}
    stacked["depth"] = np.round(
        np.clip(stacked["depth"] / max_depth, 0.0, 1.0) * DEPTH_LEVELS
    ).astype(np.uint8)
    return Rollouts(stacked, ended, successes)


# ---------------------------------------------------------------------------------------------
# the fit


def load_shards(paths: Sequence[Path]) -> dict[str, np.ndarray]:
    arrays: dict[str, list[np.ndarray]] = {}
    for path in paths:
        with np.load(path) as shard:
            for key in (*OBSERVATION_ARRAYS, "action"):
                arrays.setdefault(key, []).append(shard[key])
    return {key: np.concatenate(values) for key, values in arrays.items()}


def action_weights(labels: np.ndarray, masked: bool = True) -> np.ndarray:
    """float32 [N, 3]: which action values count (u1 always; u2 on forward, u3 on turn labels;
    all of them unless ``masked``)."""
    if not masked:
        return np.ones(labels.shape, np.float32)
    turn = labels[:, 0] > 0.5
    return np.stack([np.ones(len(labels)), ~turn, turn], axis=1).astype(np.float32)


def _inputs(data: dict[str, np.ndarray], idx: np.ndarray, max_depth: float) -> list[torch.Tensor]:
    import torch

    depth = torch.from_numpy(data["depth"][idx]).float() * (max_depth / DEPTH_LEVELS)
    return [depth, *(torch.from_numpy(data[key][idx]) for key in OBSERVATION_ARRAYS[1:])]


def fit(
    network: PolicyNetwork,
    data: dict[str, np.ndarray],
    config: DaggerConfig,
    generator: torch.Generator,
) -> float:
    """Fit the network's mean to the labels (config.fit_steps Adam steps), then set its log
    standard deviations to their maximum-likelihood values; the mean loss of the last 50 steps."""
    import torch

    max_depth = float(network.arguments["max_depth"])
    labels = torch.from_numpy(data["action"])
    weights = torch.from_numpy(action_weights(data["action"], config.masked_loss))
    params = [p for name, p in network.named_parameters() if name != "log_std"]
    optimizer = torch.optim.Adam(params, lr=config.learning_rate)
    network.train()
    losses = []
    n = len(labels)
    for _ in range(config.fit_steps):
        idx = torch.randint(n, (min(config.batch_size, n),), generator=generator).numpy()
        pred = network(*_inputs(data, idx, max_depth))
        w = weights[idx]
        loss = (((pred - labels[idx]) ** 2) * w).sum() / w.sum()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    network.eval()
    squared = torch.zeros(3, dtype=torch.float64)
    counts = torch.zeros(3, dtype=torch.float64)
    with torch.no_grad():
        for start in range(0, n, 1024):
            idx = np.arange(start, min(start + 1024, n))
            pred = network(*_inputs(data, idx, max_depth))
            w = weights[idx]
            squared += (((pred - labels[idx]) ** 2) * w).sum(0).double()
            counts += w.sum(0).double()
        rms = torch.sqrt(squared / counts.clamp(min=1.0)).clamp(min=1e-3)
        network.log_std.copy_(torch.log(rms).float())
    return float(np.mean(losses[-50:]))


# ---------------------------------------------------------------------------------------------
# the run


def beta_of(config: DaggerConfig, iteration: int) -> float:
    return float(config.beta_decay**iteration)


def iteration_seeds(
    seed: int, iteration: int
) -> tuple[np.random.Generator, int, np.random.Generator]:
    """(the rollouts' numpy Generator, the fit's torch seed, the val rollouts' Generator) of
    one iteration."""
    rollout, fitting, val = np.random.SeedSequence(seed, spawn_key=(iteration,)).spawn(3)
    return (
        np.random.default_rng(rollout),
        int(fitting.generate_state(1, np.uint64)[0] >> 1),
        np.random.default_rng(val),
    )


def initial_network(config: DaggerConfig, max_depth: float) -> PolicyNetwork:
    import torch

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        return PolicyNetwork(config.depth_resolution, max_depth)


def completed_iterations(out: Path) -> int:
    """How many iterations of the run folder are complete (shard and policy written)."""
    n = 0
    while (out / "dataset" / f"iter_{n:03d}.npz").is_file() and (
        out / "policies" / f"iter_{n:03d}.pt"
    ).is_file():
        n += 1
    return n


def write_shard(path: Path, arrays: dict[str, np.ndarray]) -> None:
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez_compressed(tmp, **arrays)  # type: ignore[arg-type]  # numpy's stub: allow_pickle
    tmp.replace(path)


def write_curve(out: Path, rows: list[dict]) -> None:
    tmp = out / "learning_curve.csv.tmp"
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(CURVE_COLUMNS))
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(out / "learning_curve.csv")


def train_dagger(
    out: Path,
    episodes: str | Path,
    config: DaggerConfig,
    *,
    val_episodes: str | Path | None = None,
    resume: bool = False,
    init: Path | None = None,
    progress: bool = True,
) -> Path:
    """Run DAgger (module docstring) into the run folder ``out``; returns out/best.pt (out/policy.pt
    without val episodes). ``resume``: continue after the last complete iteration. ``init``: a
    PolicyNetwork file the student starts from (a warm start; recorded in config.json)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with RunLock(out):
        return _run(out, Path(episodes), config, val_episodes, resume, init, progress)


def _run(
    out: Path,
    episodes: Path,
    config: DaggerConfig,
    val_episodes: str | Path | None,
    resume: bool,
    init: Path | None,
    progress: bool,
) -> Path:
    import torch
    from tqdm import tqdm

    from .envs import SosEnv

    torch.set_num_threads(int(config.torch_threads))
    # an iteration stopped after its policy file but before its curve row is redone
    done = min(completed_iterations(out), len(read_rows(out)))
    if done and not resume:
        raise DaggerError(
            f"{out} holds {done} DAgger iterations; continue them with --resume or "
            "choose another --out"
        )
    record = {
        "algorithm": "dagger",
        "task": "pointnav",
        **portable_source({"episodes": str(episodes)}),
        "val": None if val_episodes is None else portable_source({"episodes": str(val_episodes)}),
        **{k: v for k, v in dataclasses.asdict(config).items()},
    }
    record["depth_resolution"] = list(config.depth_resolution)
    record["steps"] = (
        config.iterations * -(-config.steps_per_iteration // config.envs) * config.envs
    )
    if init is not None:
        record["init"] = {"file": Path(init).name, "sha256": file_sha256(Path(init))}
    record = json.loads(json.dumps(record))  # as config.json will hold it (tuples as lists)
    config_path = out / "config.json"
    if done and config_path.is_file():
        previous = json.loads(config_path.read_text())
        free = ("iterations", "steps")
        if {k: v for k, v in previous.items() if k not in free} != {
            k: v for k, v in record.items() if k not in free
        }:
            raise DaggerError(
                f"{config_path}: the run was started with other arguments; resume it with "
                "the same ones (only --iterations may change)"
            )
    config_path.write_text(json.dumps(record, indent=2) + "\n")
    (out / "dataset").mkdir(exist_ok=True)
    (out / "policies").mkdir(exist_ok=True)

    def make_envs(path: str | Path, ceilings: CeilingRandomisation | None) -> list[SosEnv]:
        return [
            SosEnv(
                path,
                task="pointnav",
                mode=config.mode,
                depth_resolution=config.depth_resolution,
                ceilings=ceilings,
            )
            for _ in range(config.envs)
        ]

    envs = make_envs(episodes, config.ceilings)
    val_envs = make_envs(val_episodes, None) if val_episodes is not None else None
    max_depth = depth_limit(envs[0])
    if done:
        network = PolicyNetwork.load(out / "policies" / f"iter_{done - 1:03d}.pt")
    elif init is not None:
        network = PolicyNetwork.load(init)
        if network.depth_resolution != tuple(config.depth_resolution):
            raise DaggerError(
                f"{init}: a network for {network.depth_resolution} depth images; this run "
                f"renders {tuple(config.depth_resolution)} (--depth-size)"
            )
    else:
        network = initial_network(config, max_depth)
    rows = read_rows(out)[:done]
    val_indices = (
        spread_indices(val_envs[0].episode_count, config.val_limit) if val_envs is not None else []
    )
    bar = tqdm(
        total=config.iterations, initial=done, unit="iter", desc="dagger", disable=not progress
    )
    try:
        with sigterm_stops_training():
            for iteration in range(done, config.iterations):
                rng, torch_seed, val_rng = iteration_seeds(config.seed, iteration)
                beta = beta_of(config, iteration)
                t0 = time.time()
                rollouts = collect(envs, network, config, beta, rng, config.steps_per_iteration)
                shard = out / "dataset" / f"iter_{iteration:03d}.npz"
                write_shard(shard, rollouts.arrays)
                t1 = time.time()
                data = load_shards(
                    [out / "dataset" / f"iter_{i:03d}.npz" for i in range(iteration + 1)]
                )
                generator = torch.Generator().manual_seed(torch_seed)
                loss = fit(network, data, config, generator)
                network.num_timesteps = len(data["action"])
                network.save(out / "policies" / f"iter_{iteration:03d}.pt")
                t2 = time.time()
                val = math.nan
                if val_envs is not None:
                    val = pointgoal_success(
                        val_envs,
                        functools.partial(
                            acting_student, network, val_rng if config.sampled else None
                        ),
                        val_indices,
                    )
                t3 = time.time()
                rows.append(
                    {
                        "iteration": iteration,
                        "beta": f"{beta:.6g}",
                        "samples": len(rollouts.arrays["action"]),
                        "total_samples": len(data["action"]),
                        "rollout_episodes": rollouts.episodes,
                        "rollout_pointgoal_success": (
                            f"{rollouts.successes / max(rollouts.episodes, 1):.4f}"
                        ),
                        "val_episodes": len(val_indices),
                        "val_pointgoal_success": f"{val:.4f}",
                        "fit_loss": f"{loss:.5f}",
                        "log_std": " ".join(f"{v:.3f}" for v in network.log_std.tolist()),
                        "rollout_s": f"{t1 - t0:.1f}",
                        "fit_s": f"{t2 - t1:.1f}",
                        "val_s": f"{t3 - t2:.1f}",
                    }
                )
                write_curve(out, rows)
                finish_iteration(out, rows)
                bar.update(1)
                bar.set_postfix(val_sr=f"{val:.3f}", samples=len(data["action"]))
    except KeyboardInterrupt:
        last = completed_iterations(out)
        raise TrainingStopped(
            out / "policies" / f"iter_{last - 1:03d}.pt" if last else None
        ) from None
    finally:
        bar.close()
    return out / ("best.pt" if val_envs is not None else "policy.pt")


def read_rows(out: Path) -> list[dict]:
    path = out / "learning_curve.csv"
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def best_iteration(rows: list[dict]) -> int | None:
    """The iteration with the highest val point-goal success (the first on ties), or None."""
    scored = [
        (float(r["val_pointgoal_success"]), -int(r["iteration"]))
        for r in rows
        if not math.isnan(float(r["val_pointgoal_success"]))
    ]
    return -max(scored)[1] if scored else None


def finish_iteration(out: Path, rows: list[dict]) -> None:
    """policy.pt: the last iteration; best.pt: the best on val (copies of policies/iter_N.pt)."""
    last = int(rows[-1]["iteration"])
    for name, iteration in (("policy.pt", last), ("best.pt", best_iteration(rows))):
        if iteration is None:
            continue
        tmp = out / (name + ".tmp")
        shutil.copyfile(out / "policies" / f"iter_{iteration:03d}.pt", tmp)
        tmp.replace(out / name)


def describe_best(out: Path) -> str:
    """One line: the best iteration on val and its point-goal success."""
    rows = read_rows(Path(out))
    best = best_iteration(rows)
    if best is None:
        return "no val episodes: policy.pt is the last iteration"
    row = rows[best]
    return (
        f"best on val: iteration {best} ({row['total_samples']} samples), point-goal "
        f"success {float(row['val_pointgoal_success']):.1%} -> best.pt"
    )


__all__ = [
    "DaggerConfig",
    "DaggerError",
    "collect",
    "fit",
    "train_dagger",
]
