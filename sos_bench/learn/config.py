"""The recipes of training runs: PPO's (``TrainConfig``, and what its config.json records of it)
and DAgger's (``DaggerConfig``).

Torch-free, so that `sos-bench train` takes its defaults from here without importing the learn
extra; the training itself is ``sos_bench.learn.train.train_ppo`` and
``sos_bench.learn.dagger.train_dagger``.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..conditions import DEFAULT_CONDITIONS, Conditions
from ..io_utils import file_sha256
from ..memory import MEMORY_CHANNELS
from .registration import TASKS, VEC_ENVS
from .rewards import checked_collision_penalty
from .runs import DEFAULT_LEARNING_RATE

ALGORITHMS = ("ppo", "appo")
"""TrainConfig.algorithm: PPO (sos_bench.learn.fast_ppo.FastPPO) or PPO with the learner one
rollout behind collection (sos_bench.learn.appo.APPO)."""

if TYPE_CHECKING:
    from .ceilings import CeilingRandomisation


def portable_source(source: dict) -> dict:
    """The episode source as config.json records it: a dataset split as named; an episode file
    or folder by its name and its ``episodes_sha256`` (what identifies it on any machine), never
    by the path it had on the machine that trained."""
    if "episodes" not in source:
        return dict(source)
    from ..episodes.io import episodes_sha256

    path = Path(source["episodes"])
    return {"episodes": path.name, "episodes_sha256": episodes_sha256(path)}


@dataclass(frozen=True)
class TrainConfig:
    """A PPO run's recipe (``sos-bench train``); ``record`` gives the config.json it writes.

    ``task``: one of TASKS (inspection, pointnav; tour: sos/InspectionTour-v1 on tour episodes,
    the paper's network reading the single-target keys, which hold the nearest unseen target).
    Episodes: an episode file (``episodes``) or on-the-fly sampling from a dataset split
    (``dataset``, ``split``; about 0.2 s of ground truth per episode). ``vec_env``: one of
    VEC_ENVS: ``batched`` (SosVecEnv: all envs stepped in one batched simulator call, the
    default), ``dummy`` (DummyVecEnv: one env after another), ``subprocess`` (SubprocVecEnv).
    ``ceilings``: the ceiling randomisation of every env (sos_bench.learn.ceilings; None: the
    scenes as they are). ``init``: warm start of a new run from an SB3 checkpoint (.zip: policy
    and value networks) or a PolicyNetwork file (.pt: the policy part; the value network starts
    fresh); ignored when resuming. ``conditions``: the visibility rule and the noise models of
    every env (sos_bench.conditions), so that a policy can be trained with noise.
    ``memory_cells``: N > 0 gives the network the egocentric memory [C, N, N] of
    sos_bench.memory (0: the paper's network, without memory), of ``memory_channels`` channels
    (a resumed run keeps those of its config; runs from before the bump channel have 2).
    ``max_action_std``: the standard deviation of the policy's Gaussian is capped at this
    value (every action value) before every rollout, so that training acts nearly as a
    deterministic evaluation does (None: learned freely, as SB3 does). ``collision_penalty``:
    subtracted from the reward of every non-terminal step the simulator cut short
    (sos_bench.learn.rewards; 0: the paper's and habitat's rewards; a resumed run keeps its
    config's). ``torch_threads``: torch threads while the envs are stepped (the network's forward
    pass on a few observations); ``update_threads``: during the PPO update, while the envs
    wait (sos_bench.learn.fast_ppo; the same update on any count, within float rounding; not
    recorded in config.json, as the machine is not); None: ``learner_threads``'s default.
    ``workers``: the worker processes of ``vec_env="processes"`` (``vec_workers``: no more
    than ``envs``; not recorded, as the machine is not). ``algorithm``: one of ALGORITHMS,
    ``ppo`` or ``appo`` (sos_bench.learn.appo: the update of rollout k beside the collection
    of rollout k+1, one update stale; its learner runs on ``torch_threads``, so
    ``update_threads`` is refused; recorded in config.json where not ppo)."""

    task: str
    steps: int
    envs: int = 8
    seed: int = 0
    episodes: str | Path | None = None
    dataset: str | None = None
    split: str = "train"
    depth_resolution: tuple[int, int] = (64, 64)
    mode: str = "ncns"
    checkpoint_every: int = 50_000
    n_steps: int = 256
    batch_size: int = 256
    n_epochs: int = 4
    learning_rate: float = DEFAULT_LEARNING_RATE
    torch_threads: int = 1
    update_threads: int | None = None
    vec_env: str = "batched"
    workers: int = 2
    ceilings: CeilingRandomisation | None = None
    init: Path | None = None
    conditions: Conditions = DEFAULT_CONDITIONS
    memory_cells: int = 0
    memory_channels: int = MEMORY_CHANNELS
    max_action_std: float | None = None
    collision_penalty: float = 0.0
    algorithm: str = "ppo"

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ValueError(f"task must be one of {', '.join(TASKS)}")
        if self.algorithm not in ALGORITHMS:
            raise ValueError(
                f"algorithm must be one of {', '.join(ALGORITHMS)}, got {self.algorithm!r}"
            )
        if self.algorithm == "appo" and self.update_threads is not None:
            raise ValueError(
                "update_threads is for algorithm ppo: appo's learner runs beside collection, "
                "on torch_threads"
            )
        if self.vec_env not in VEC_ENVS:
            raise ValueError(f"vec_env must be one of {', '.join(VEC_ENVS)}, got {self.vec_env!r}")
        if int(self.workers) < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers!r}")
        if (self.episodes is None) == (self.dataset is None):
            raise ValueError("give episodes (an episode file) or dataset (on-the-fly sampling)")
        if len(self.depth_resolution) != 2:
            raise ValueError(
                f"depth_resolution must be (height, width), got {self.depth_resolution!r}"
            )
        checked_collision_penalty(self.collision_penalty)
        for name in ("torch_threads", "update_threads"):
            value = getattr(self, name)
            if value is not None and int(value) < 1:
                raise ValueError(f"{name} must be >= 1, got {value!r}")
        if self.max_action_std is not None and not self.max_action_std > 0:
            raise ValueError(f"max_action_std must be > 0, got {self.max_action_std!r}")

    @property
    def vec_workers(self) -> int:
        """The worker processes ``vec_env="processes"`` starts: ``workers``, at most ``envs``."""
        return min(int(self.workers), int(self.envs))

    @property
    def learner_threads(self) -> int:
        """Torch threads of the PPO update: ``update_threads``, or by default two where the
        machine has two cores (the envs wait during the update), never fewer than
        ``torch_threads``; where OMP_NUM_THREADS is set (torch's own convention: e.g. one
        per process when several trainings or test processes share the cores), that count."""
        if self.update_threads is not None:
            return int(self.update_threads)
        omp = os.environ.get("OMP_NUM_THREADS", "")
        cores = int(omp) if omp.isdigit() and int(omp) >= 1 else min(2, os.cpu_count() or 1)
        return max(int(self.torch_threads), cores)

    @property
    def source(self) -> dict[str, Any]:
        """The episode source as SosEnv takes it: an episode file, or a dataset's split."""
        if self.dataset is None:
            return {"episodes": str(self.episodes)}
        return {"dataset": self.dataset, "split": self.split}

    def record(self, earlier_init: dict | None = None) -> dict[str, Any]:
        """The run's config.json; ``earlier_init``: the warm start recorded by the first part
        of a resumed run, kept when this part has none."""
        config: dict[str, Any] = {
            "task": self.task,
            "steps": self.steps,
            "envs": self.envs,
            "seed": self.seed,
            **portable_source(self.source),
            "depth_resolution": list(self.depth_resolution),
            "mode": self.mode,
            "n_steps": self.n_steps,
            "batch_size": self.batch_size,
            "n_epochs": self.n_epochs,
            "learning_rate": self.learning_rate,
            "ceilings": None if self.ceilings is None else dataclasses.asdict(self.ceilings),
        }
        if not self.conditions.is_default:
            config["conditions"] = self.conditions.to_dict()
        if self.memory_cells:
            config["memory_cells"] = int(self.memory_cells)
            config["memory_channels"] = int(self.memory_channels)
        if self.collision_penalty:
            config["collision_penalty"] = float(self.collision_penalty)
        if self.max_action_std is not None:
            config["max_action_std"] = float(self.max_action_std)
        if self.algorithm != "ppo":
            config["algorithm"] = self.algorithm
        if self.init is not None:
            config["init"] = {"file": Path(self.init).name, "sha256": file_sha256(Path(self.init))}
        elif earlier_init is not None:
            config["init"] = earlier_init
        return config

    def env_options(self) -> dict[str, Any]:
        """The keyword arguments of every training env (SosEnv, or gym.make of its task's id)."""
        return {
            **self.source,
            "mode": self.mode,
            "depth_resolution": (self.depth_resolution[0], self.depth_resolution[1]),
            "ceilings": self.ceilings,
            "visibility": self.conditions.visibility,
            "depth_noise": self.conditions.depth_noise,
            "actuation_noise": self.conditions.actuation_noise,
            "memory_cells": self.memory_cells,
            "memory_channels": self.memory_channels,
            "collision_penalty": self.collision_penalty,
        }


@dataclass(frozen=True)
class DaggerConfig:
    """A DAgger run's recipe (sos_bench.learn.dagger); every value is recorded in its
    config.json."""

    iterations: int = 20
    steps_per_iteration: int = 4096
    """Labelled states per iteration (env steps, rounded up to a multiple of envs)."""
    envs: int = 16
    seed: int = 0
    mode: str = "cs"
    depth_resolution: tuple[int, int] = (64, 64)
    beta_decay: float = 0.5
    """Iteration i executes the expert's action with probability beta_decay ** i."""
    fit_steps: int = 400
    """Adam steps per iteration, on minibatches drawn from the whole aggregated dataset."""
    batch_size: int = 256
    learning_rate: float = 3e-4
    sampled: bool = True
    """The student samples its actions from its Gaussian (as ``ddppo`` is evaluated) in the
    rollouts and on val; False: it acts with the mean (which stalls: a mean turn of ~0 where
    the labels disagree on the side)."""
    masked_loss: bool = False
    """Fit u2 on forward labels and u3 on turn labels only (the simulator ignores the other);
    False: every value, so that a sampled flip of u1 meets u2 or u3 near 0, harmless."""
    heading_tolerance: float = 0.3
    """rad: the expert moves forward instead of turning when the heading error is this small
    (the sampled student's turns are off by some 20 degrees)."""
    waypoint_reach: float = 0.05
    """m: a path vertex this near counts as reached."""
    val_limit: int | None = None
    """Val episodes evaluated per iteration (spread evenly over the file); None: all."""
    torch_threads: int = 1
    ceilings: CeilingRandomisation | None = None
    """The training envs' ceiling randomisation (sos_bench.learn.ceilings); val sees the scenes
    as they are."""
