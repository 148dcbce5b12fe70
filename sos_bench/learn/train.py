"""PPO training (stable-baselines3) of the paper's policy and of a DD-PPO-style point-goal baseline.

Network (paper Fig. 5, sos_bench.learn.network): SB3's MultiInputPolicy with the
ObservationEncoder as features extractor and MLP heads for the policy and the value (64, 64).
The update is sos_bench.learn.fast_ppo.FastPPO's (SB3's PPO update, cheaper on CPU); with
``algorithm="appo"``, sos_bench.learn.appo.APPO's (the same update, one rollout behind
collection, beside it).
Checkpoints are SB3 zip files; the policy part is also exported as a PolicyNetwork file that
`sos_bench/baselines/learned.py` loads with torch alone (no stable-baselines3 at evaluation time).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any, NoReturn, cast

import numpy as np

from ..executors import RunLock
from ..memory import FIRST_MEMORY_CHANNELS, MEMORY_CHANNELS, MEMORY_KEY
from ..modes import Outcome
from .config import TrainConfig
from .network import NET_ARCH, ObservationEncoder, PolicyNetwork, build_without_rng
from .registration import TASK_ENV_IDS

if TYPE_CHECKING:
    import gymnasium as gym
    import torch
    from gymnasium import spaces
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
    from stable_baselines3.common.vec_env import VecEnv

# "module:id" makes gym.make import the module (and so register the ids) in subprocesses too
TASK_ENV = {task: f"sos_bench.learn.envs:{env_id}" for task, env_id in TASK_ENV_IDS.items()}


def make_extractor_class() -> type[BaseFeaturesExtractor]:
    """The SB3 features extractor wrapping ObservationEncoder (defined lazily: SB3 is imported
    only when training)."""
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class PaperFeatures(BaseFeaturesExtractor):
        def __init__(self, observation_space: spaces.Dict, max_depth: float = 10.0) -> None:
            depth_shape = observation_space["depth"].shape
            if depth_shape is None:
                raise ValueError("the observation space's 'depth' has no shape")
            memory = observation_space.spaces.get(MEMORY_KEY)
            shape = None if memory is None else memory.shape
            cells = 0 if shape is None else int(shape[-1])
            channels = MEMORY_CHANNELS if shape is None else int(shape[0])
            features = ObservationEncoder(
                depth_shape, max_depth, memory_cells=cells, memory_channels=channels
            )
            super().__init__(observation_space, features_dim=features.out_dim)
            self.features = features

        def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
            return self.features(
                obs["depth"],
                obs["target_vector"],
                obs["target_angle"],
                obs["prev_actions"],
                obs.get(MEMORY_KEY),
            )

    return PaperFeatures


def ppo_policy_kwargs() -> dict:
    """policy_kwargs of SB3's MultiInputPolicy for the paper's network."""
    return {
        "features_extractor_class": make_extractor_class(),
        "net_arch": {"pi": list(NET_ARCH), "vf": list(NET_ARCH)},
    }


class LearningCurve:
    """Episode statistics from the vector env's infos -> a CSV learning curve and progress bar."""

    def __init__(self, path: Path, total: int, start: int) -> None:
        from tqdm import tqdm

        self.path = path
        self.new = not path.exists()
        # closed by close(): the curve is appended to for the whole of training
        self.file = open(path, "a", newline="")  # noqa: SIM115
        self.writer = csv.writer(self.file)
        if self.new:
            self.writer.writerow(
                [
                    "timesteps",
                    "episodes",
                    "episode_reward_mean",
                    "success_rate",
                    "collision_rate",
                    "episode_length_mean",
                    "steps_per_s",
                    "elapsed_s",
                ]
            )
        self.rewards: deque[float] = deque(maxlen=200)
        self.success: deque[bool] = deque(maxlen=200)
        self.collision: deque[bool] = deque(maxlen=200)
        self.lengths: deque[int] = deque(maxlen=200)
        self.episodes = 0
        self.t0 = time.time()
        self.bar = tqdm(total=total, initial=start, unit="step", desc="training", smoothing=0.05)

    def write_row(self, steps: int, rate: float, now: float) -> None:
        """One row: the statistics of the last 200 episodes at ``steps`` env steps."""
        self.writer.writerow(
            [
                steps,
                self.episodes,
                f"{np.mean(self.rewards):.4f}",
                f"{np.mean(self.success):.4f}",
                f"{np.mean(self.collision):.4f}",
                f"{np.mean(self.lengths):.2f}",
                f"{rate:.1f}",
                f"{now - self.t0:.1f}",
            ]
        )
        self.file.flush()

    def close(self) -> None:
        self.bar.close()
        self.file.close()


def cap_action_std(model: PPO, max_std: float) -> None:
    """Cap the standard deviation of the policy's Gaussian (every action value) at max_std."""
    import torch

    with torch.no_grad():
        model.policy.log_std.clamp_(max=math.log(max_std))


def make_callback(
    curve: LearningCurve, out: Path, every: int, envs: int, max_action_std: float | None = None
) -> BaseCallback:
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    class Callback(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.last_row = 0
            self.last_ckpt = 0
            self.ep_reward = np.zeros(envs)
            self.ep_len = np.zeros(envs, dtype=int)
            self.t_last, self.n_last = time.time(), 0

        def _on_training_start(self) -> None:
            # a resumed run counts on from its checkpoint: its next row and checkpoint are due
            # where they would have been had it never stopped
            n0 = self.num_timesteps
            self.last_row = self.n_last = n0
            self.last_ckpt = n0 - n0 % every

        def _on_rollout_start(self) -> None:
            # before every rollout, so after every update: the rollouts act with the cap
            if max_action_std is not None and isinstance(self.model, PPO):
                cap_action_std(self.model, max_action_std)

        def _on_step(self) -> bool:
            rewards = self.locals["rewards"]
            dones = self.locals["dones"]
            infos = self.locals["infos"]
            self.ep_reward += rewards
            self.ep_len += 1
            for i in np.flatnonzero(dones):
                outcome = infos[i].get("outcome")
                curve.rewards.append(self.ep_reward[i])
                curve.success.append(outcome == Outcome.SUCCESS)
                curve.collision.append(outcome == Outcome.COLLISION)
                curve.lengths.append(self.ep_len[i])
                curve.episodes += 1
                self.ep_reward[i], self.ep_len[i] = 0.0, 0
            # SB3 ends with a whole rollout, past the total steps: the bar stops at its total
            done = min(self.num_timesteps, int(curve.bar.total or self.num_timesteps))
            curve.bar.update(max(0, done - int(curve.bar.n)))
            n = self.num_timesteps
            if n - self.last_row >= 2048 and curve.rewards:
                now = time.time()
                rate = (n - self.n_last) / max(now - self.t_last, 1e-9)
                self.t_last, self.n_last = now, n
                curve.write_row(n, rate, now)
                curve.bar.set_postfix(
                    sr=f"{np.mean(curve.success):.2f}", rew=f"{np.mean(curve.rewards):.1f}"
                )
                self.last_row = n
            if n - self.last_ckpt >= every:
                if not isinstance(self.model, PPO):
                    raise TypeError(
                        f"the callback saves PPO models, not {type(self.model).__name__}"
                    )
                save_checkpoint(self.model, out)
                self.last_ckpt = n
            return True

    return Callback()


def save_checkpoint(model: PPO, out: Path) -> Path:
    """Write out/checkpoints/step_N.zip (SB3, resumable) and out/policy.pt (torch-only export)."""
    ckpt_dir = out / "checkpoints"
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    path = ckpt_dir / f"step_{model.num_timesteps:09d}.zip"
    tmp = path.with_suffix(".tmp.zip")
    model.save(tmp)
    tmp.replace(path)
    export_policy(model, out / "policy.pt")
    return path


def network_arguments(observation_space: Any) -> dict[str, Any]:
    """PolicyNetwork's arguments for a SosEnv observation space (the depth image's size and
    range; the memory's cells and channels where it has one), as either engine trains it."""
    depth = observation_space["depth"]
    arguments: dict[str, Any] = {
        "depth_resolution": list(depth.shape),
        "max_depth": float(depth.high.max()),
        "net_arch": list(NET_ARCH),
    }
    memory = observation_space.spaces.get(MEMORY_KEY)
    if memory is not None:
        arguments["memory_channels"] = int(memory.shape[0])
        arguments["memory_cells"] = int(memory.shape[-1])
    return arguments


def policy_network(model: PPO) -> PolicyNetwork:
    """The policy part of a PPO model (features, policy MLP, action head, log_std) as a
    PolicyNetwork, which acts with torch alone."""
    import torch
    from gymnasium import spaces

    obs_space = model.observation_space
    depth = obs_space["depth"] if isinstance(obs_space, spaces.Dict) else None
    if not isinstance(depth, spaces.Box):
        raise TypeError("the model's observation space has no 'depth' Box (not a SosEnv model)")
    policy = model.policy
    features = policy.features_extractor.features
    if not isinstance(features, ObservationEncoder):
        raise TypeError("the model's features extractor is not the paper's ObservationEncoder")
    network = build_without_rng(PolicyNetwork, network_arguments(obs_space))
    network.encoder.load_state_dict(features.state_dict())
    network.policy_mlp.load_state_dict(policy.mlp_extractor.policy_net.state_dict())
    network.action_mean.load_state_dict(policy.action_net.state_dict())
    with torch.no_grad():
        network.log_std.copy_(policy.log_std)
    network.num_timesteps = int(model.num_timesteps)
    return network


def export_policy(model: PPO, path: Path) -> None:
    """Save the policy part of a PPO model as a network file (sos_bench.learn.network)."""
    policy_network(model).save(path)


def load_grown(module: torch.nn.Module, source: dict[str, torch.Tensor]) -> None:
    """Load ``source`` into ``module``, which may have grown a memory branch: a parameter of
    the same shape is copied; a 2-D weight with more columns (a layer after the encoder, whose
    output gained the memory's features at its end) gets the source in its first columns and
    zeros in the rest, so that the module computes what the source did; a parameter the source
    lacks (the memory branch) keeps its initial value. Any other difference raises ValueError."""
    import torch

    own = module.state_dict()
    missing = set(source) - set(own)
    if missing:
        raise ValueError(f"parameters not in this network: {', '.join(sorted(missing))}")
    grown = {}
    for key, value in own.items():
        if key not in source:
            if ".memory." not in f".{key}":
                raise ValueError(f"the source has no {key}")
            grown[key] = value
            continue
        old = source[key]
        if old.shape == value.shape:
            grown[key] = old
        elif old.dim() == 2 and old.shape[0] == value.shape[0] and old.shape[1] < value.shape[1]:
            padded = torch.zeros_like(value)
            padded[:, : old.shape[1]] = old
            grown[key] = padded
        else:
            raise ValueError(f"{key}: {tuple(old.shape)} does not fit {tuple(value.shape)}")
    module.load_state_dict(grown)


def warm_start(model: PPO, init: Path) -> None:
    """Copy into ``model`` the weights of an SB3 checkpoint (.zip: the whole policy, value
    network included) or of a PolicyNetwork file (.pt: encoder, policy MLP, action head and
    log-std; the value network keeps its fresh weights). The observation spaces must agree,
    except that the model may have a memory the source lacks (``load_grown``: it starts
    acting exactly as the source did)."""
    import torch
    from stable_baselines3 import PPO

    from ..errors import SosBenchError

    init = Path(init)
    if not init.is_file():
        raise SosBenchError(f"{init}: no such warm-start file (--init takes a .zip or a .pt)")
    policy = model.policy
    try:
        if init.suffix == ".zip":
            source = PPO.load(init, device="cpu")
            load_grown(policy, source.policy.state_dict())
            return
        network = PolicyNetwork.load(init)
        for extractor in {policy.features_extractor, policy.pi_features_extractor}:
            features = extractor.features
            if not isinstance(features, ObservationEncoder):
                raise ValueError("the model's features extractor is not the ObservationEncoder")
            load_grown(features, network.encoder.state_dict())
        load_grown(policy.mlp_extractor.policy_net, network.policy_mlp.state_dict())
        policy.action_net.load_state_dict(network.action_mean.state_dict())
        with torch.no_grad():
            policy.log_std.copy_(network.log_std)
    except (RuntimeError, ValueError, KeyError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise SosBenchError(
            f"{init}: cannot warm-start from it (another network or observation size?): {first}"
        ) from None


class TrainingStopped(KeyboardInterrupt):
    """Training was stopped by SIGTERM or Ctrl-C; the checkpoint at ``path`` holds its state."""

    def __init__(self, path: Path | None = None) -> None:
        super().__init__(str(path))
        self.path = path


@contextmanager
def sigterm_stops_training() -> Iterator[None]:
    """SIGTERM (a cluster's pre-emption, `kill`) stops training like Ctrl-C does, so that the
    `finally` below still writes a checkpoint."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> NoReturn:
        raise TrainingStopped()

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def latest_checkpoint(out: Path) -> Path | None:
    ckpts = sorted((out / "checkpoints").glob("step_*.zip"))
    return ckpts[-1] if ckpts else None


def resumed_config(
    config: TrainConfig, out: Path, engine: str = "sb3"
) -> tuple[TrainConfig, dict | None]:
    """(``config`` with what a resumed run keeps of its folder's first part, that part's
    config.json or None). With a checkpoint to resume, the engine (``sos-bench train
    --engine``; config.json's ``engine``, sb3 where absent) and the network's memory must be
    the same (SosBenchError otherwise), and so must the algorithm (config.json's
    ``algorithm``, ppo where absent); its memory channels and collision penalty are the
    config's."""
    path = out / "config.json"
    if not path.is_file():
        return config, None
    earlier = json.loads(path.read_text())
    if latest_checkpoint(out) is None:
        return config, earlier
    if earlier.get("engine", "sb3") != engine:
        from ..errors import SosBenchError

        trained = earlier.get("engine", "sb3")
        raise SosBenchError(
            f"{out}: trained by --engine {trained}; resume it with --engine {trained}"
        )
    algorithm = earlier.get("algorithm", "ppo")
    if algorithm != config.algorithm:
        from ..errors import SosBenchError

        raise SosBenchError(
            f"{out}: trained by --algorithm {algorithm}; resume it with --algorithm {algorithm}"
        )
    before = int(earlier.get("memory_cells", 0))
    if before != config.memory_cells:
        from ..errors import SosBenchError

        raise SosBenchError(
            f"{out}: its network has "
            + (f"a memory of {before} x {before} cells" if before else "no memory")
            + f"; resume it with --memory {before}"
        )
    kept: dict[str, Any] = {"collision_penalty": float(earlier.get("collision_penalty", 0.0))}
    if before:
        kept["memory_channels"] = int(earlier.get("memory_channels", FIRST_MEMORY_CHANNELS))
    return dataclasses.replace(config, **kept), earlier


def make_vec_env(config: TrainConfig) -> VecEnv:
    """The training envs of ``config`` (env i reset with seed + i), in its vector env."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from .envs import SosEnv  # (registers the ids)
    from .vecenv import SosProcessVecEnv, SosVecEnv

    options = config.env_options()

    def make(i: int) -> Callable[[], gym.Env]:
        def thunk() -> gym.Env:
            env: gym.Env
            if config.vec_env in ("batched", "processes"):
                env = SosEnv(task=config.task, **options)
            else:
                env = gym.make(TASK_ENV[config.task], **options)
            env.reset(seed=config.seed + i)
            return env

        return thunk

    if config.vec_env == "processes":
        sos_fns = cast("list[Callable[[], SosEnv]]", [make(i) for i in range(config.envs)])
        venv: VecEnv = SosProcessVecEnv(sos_fns, config.vec_workers)
        venv.seed(config.seed)
        return venv
    vec_cls = {
        "batched": SosVecEnv,
        "dummy": DummyVecEnv,
        "subprocess": SubprocVecEnv if config.envs > 1 else DummyVecEnv,
    }[config.vec_env]
    venv = vec_cls([make(i) for i in range(config.envs)])
    venv.seed(config.seed)
    return venv


def ppo_model(config: TrainConfig, venv: VecEnv, checkpoint: Path | None) -> PPO:
    """The model to train (a FastPPO: SB3's PPO with the cheaper, same update of
    sos_bench.learn.fast_ppo, on ``config.learner_threads`` threads; for ``algorithm="appo"``
    an APPO, sos_bench.learn.appo, which caps the action std itself): the checkpoint's (at the
    learning rate given now, not the checkpoint's: SB3 keeps it in two attributes), or a new
    one, warm-started from ``config.init`` if given."""
    from stable_baselines3.common.utils import ConstantSchedule

    from .appo import APPO
    from .fast_ppo import FastPPO

    appo = config.algorithm == "appo"
    cls = APPO if appo else FastPPO
    threads = None if appo else config.learner_threads
    rate = config.learning_rate
    if checkpoint is not None:
        rates = {"learning_rate": rate, "lr_schedule": ConstantSchedule(rate)}
        loaded = cls.load(checkpoint, env=venv, device="cpu", custom_objects=rates)
        loaded.update_threads = threads
        if isinstance(loaded, APPO):
            loaded.max_action_std = config.max_action_std
        return loaded
    extra: dict[str, Any] = {"max_action_std": config.max_action_std} if appo else {}
    model = cls(
        "MultiInputPolicy",
        venv,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        learning_rate=rate,
        gamma=0.99,
        gae_lambda=0.95,
        clip_range=0.2,
        ent_coef=0.0,
        seed=config.seed,
        device="cpu",
        policy_kwargs=ppo_policy_kwargs(),
        update_threads=threads,
        **extra,
    )
    if config.init is not None:
        warm_start(model, Path(config.init))
    return model


def train_ppo(config: TrainConfig, out: Path, *, resume: bool = False) -> Path:
    """Train PPO as ``config`` says into the run folder ``out``; returns the path of the
    exported torch-only policy (out/policy.pt). ``resume``: continue from the newest
    checkpoint in ``out`` (``resumed_config``). The folder is locked for the whole run
    (``<out>.lock``, executors.RunLock): a second training on it fails at once naming the
    first."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with RunLock(out):
        return _train_locked(config, out, resume)


def _train_locked(config: TrainConfig, out: Path, resume: bool) -> Path:
    import torch
    from stable_baselines3.common.logger import configure

    from ..errors import SosBenchError
    from .vecenv import VecEnvWorkerError

    torch.set_num_threads(int(config.torch_threads))
    earlier = None
    if resume:
        config, earlier = resumed_config(config, out)
    record = config.record(earlier_init=None if earlier is None else earlier.get("init"))
    (out / "config.json").write_text(json.dumps(record, indent=2) + "\n")
    venv = make_vec_env(config)
    ckpt = latest_checkpoint(out) if resume else None
    model = ppo_model(config, venv, ckpt)
    model.set_logger(configure(str(out / "logs"), ["csv", "tensorboard"]))
    start = int(model.num_timesteps)
    remaining = max(0, config.steps - start)
    curve = LearningCurve(out / "learning_curve.csv", config.steps, start)
    # APPO caps the std between its updates (the callback's cap would meet a running one)
    cap = None if config.algorithm == "appo" else config.max_action_std
    callback = make_callback(curve, out, config.checkpoint_every, config.envs, cap)
    try:
        with sigterm_stops_training():
            model.learn(
                total_timesteps=remaining, reset_num_timesteps=ckpt is None, callback=callback
            )
    except KeyboardInterrupt:
        raise TrainingStopped(save_checkpoint(model, out)) from None
    except VecEnvWorkerError as error:
        # the weights of the last update; the partial rollout is lost
        path = save_checkpoint(model, out)
        raise SosBenchError(f"{error}; checkpoint {path}: resume the run with --resume") from None
    else:
        save_checkpoint(model, out)
    finally:
        curve.close()
        venv.close()
    return out / "policy.pt"


def train(
    task: str, steps: int, envs: int, seed: int, out: Path, *, resume: bool = False, **options: Any
) -> Path:
    """``train_ppo(TrainConfig(task, steps, envs, seed, **options), out, resume=resume)``:
    the keyword form (an unknown option is a TypeError)."""
    return train_ppo(TrainConfig(task, steps, envs, seed, **options), out, resume=resume)
