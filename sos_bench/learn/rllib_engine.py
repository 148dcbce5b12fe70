"""PPO on Ray's RLlib (`sos-bench train --engine rllib`): the SB3 path's network, envs and
run folder, with the environments stepped by RLlib env runners on a local Ray runtime or a
cluster (``RAY_ADDRESS``).

The network is ``PolicyNetwork`` itself (the encoder, policy MLP, action head and log-stds of
sos_bench.learn.network) inside an RLlib RLModule (new API stack, torch), with SB3's value
branch beside it (an MLP of NET_ARCH on the same encoder's features, shared as SB3 shares its
features extractor) and SB3's initialisation (orthogonal; gains sqrt 2, 0.01 for the action
head, 1 for the value head), so that ``policy.pt`` is ``PolicyNetwork.save`` of the module's
own policy part. The envs are SosEnv of the run's task with ``TrainConfig.env_options``
(reward, mode, ceilings, conditions, memory, collision penalty), env g of the run reset first
with seed + g, as the SB3 path does. PPO's settings are SB3's (rollouts of n_steps per env,
minibatches of batch_size, n_epochs, clip 0.2, no value clipping, value loss 0.5, no
entropy, gradient norm 0.5, GAE 0.95, gamma 0.99, Adam's eps 1e-5); RLlib standardises the
advantages over the whole batch, SB3 per minibatch.

The run folder is the SB3 path's (train.py): the same lock, config.json (plus
``"engine": "rllib"``), learning_curve.csv, policy.pt, and checkpoints/step_N.zip, here a zip
of RLlib's checkpoint folder with ``sos-bench-rllib.json`` (the engine and the step count),
so that ``train.latest_checkpoint`` and ``train.resumed_config`` serve both engines.
An env runner that dies stops the run with its error, after a checkpoint of the learner
(``EnvRunnerDied``); RLlib restarts nothing and waits for nothing.

Importing this module imports torch but not ray (what needs RLlib imports it when called);
``require_rllib_extra`` says in one line what to install when RLlib is missing.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import logging
import math
import os
import tempfile
import time
import uuid
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import nn

from ..errors import SosBenchError
from ..executors import RunLock, check_reachable
from ..memory import MEMORY_KEY
from ..modes import Outcome
from .config import TrainConfig
from .network import NET_ARCH, PolicyNetwork, build_without_rng
from .train import (
    LearningCurve,
    TrainingStopped,
    latest_checkpoint,
    load_grown,
    network_arguments,
    resumed_config,
    sigterm_stops_training,
)

if TYPE_CHECKING:
    import gymnasium as gym
    from ray.rllib.algorithms.algorithm import Algorithm

RLLIB_INSTALL_HINT = 'pip install "sos-bench[rllib]" (in a clone: pip install -e ".[rllib]")'
ENV_NAME = "sos-bench-train-env"
"""The name the run's env creator is registered under with Ray (``make_env``)."""
MARKER = "sos-bench-rllib.json"
"""The file inside an RLlib checkpoint zip that says whose it is and its step count."""


def require_rllib_extra() -> None:
    """A one-line SosBenchError naming the extra when RLlib (or one of its own dependencies:
    dm-tree, lz4, ...) cannot be imported."""
    try:
        importlib.import_module("ray.rllib.algorithms.ppo")
    except ImportError as err:
        raise SosBenchError(
            f"--engine rllib needs RLlib, which is not installed ({err}); install it with: "
            f"{RLLIB_INSTALL_HINT}"
        ) from None


class EnvRunnerDied(SosBenchError):
    """An env runner failed; ``path``: the checkpoint written after it, to resume from."""

    def __init__(self, message: str, path: Path) -> None:
        super().__init__(message)
        self.path = path


# -- the environments (in the env runners' processes) ------------------------------------------
_FINISHED: list[tuple[float, int, bool, bool]] = []
"""(return, length, success, collision) of the episodes this process's envs finished since the
driver last took them (``take_finished``)."""
_MADE: dict[tuple[str, int], int] = {}
"""Envs made so far by this process for each run and env runner ((run id, runner index) ->
count): the next env's index within its runner (a process may hold the envs of several runs
one after the other: those of --env-runners 0)."""


def make_env(context: Any) -> gym.Env:
    """The env creator (registered as ENV_NAME): SosEnv of the run's task and options, wrapped
    to reset first with the run's seed plus its index among all envs of the run (RLlib would
    seed env v of runner w with seed + w + v, the same seeds on several runners) and to report
    its finished episodes. ``context``: RLlib's EnvContext (worker_index: 0 for the local env
    runner, 1.. for remote ones), holding {"train_config": TrainConfig, "per_runner": n,
    "run": the run's id}."""
    import gymnasium as gym

    from .envs import SosEnv

    config: TrainConfig = context["train_config"]
    runner = max(int(getattr(context, "worker_index", 0)), 1) - 1
    key = (str(context.get("run", "")), runner)
    index = _MADE.get(key, 0)
    _MADE[key] = index + 1
    env = SosEnv(task=config.task, **config.env_options())
    own_seed = config.seed + runner * int(context["per_runner"]) + index

    class Seeded(gym.Wrapper):
        def __init__(self, inner: gym.Env) -> None:
            super().__init__(inner)
            self.first = True
            self.ret, self.length = 0.0, 0

        def reset(self, *, seed: int | None = None, options: dict | None = None) -> Any:
            first, self.first = self.first, False
            self.ret, self.length = 0.0, 0
            return self.env.reset(seed=own_seed if first else None, options=options)

        def step(self, action: Any) -> Any:
            obs, reward, terminated, truncated, info = self.env.step(action)
            self.ret += float(reward)
            self.length += 1
            if terminated or truncated:
                outcome = info.get("outcome")
                _FINISHED.append(
                    (
                        self.ret,
                        self.length,
                        outcome == Outcome.SUCCESS,
                        outcome == Outcome.COLLISION,
                    )
                )
            return obs, reward, terminated, truncated, info

    return Seeded(env)


def take_finished(runner: Any = None) -> list[tuple[float, int, bool, bool]]:
    """The episodes this process finished since the last call (run on each env runner)."""
    done = list(_FINISHED)
    _FINISHED.clear()
    return done


# -- the network -------------------------------------------------------------------------------
def sb3_initialise(network: PolicyNetwork, value: nn.Module, head: nn.Linear, seed: int) -> None:
    """SB3's ActorCriticPolicy initialisation (ortho_init): every linear and convolution layer
    orthogonal with bias 0, gain sqrt(2) but 0.01 for the action head and 1 for the value
    head; log-stds 0. Drawn from a generator of ``seed`` (not torch's global one)."""
    generator = torch.Generator().manual_seed(int(seed))

    def init(module: nn.Module, gain: float) -> None:
        for layer in module.modules():
            if isinstance(layer, (nn.Linear, nn.Conv2d)):
                nn.init.orthogonal_(layer.weight, gain=gain, generator=generator)
                if layer.bias is not None:
                    nn.init.zeros_(layer.bias)

    with torch.no_grad():
        init(network.encoder, math.sqrt(2))
        init(network.policy_mlp, math.sqrt(2))
        init(value, math.sqrt(2))
        init(network.action_mean, 0.01)
        init(head, 1.0)
        network.log_std.zero_()


def _seed_of(model_config: Any) -> int:
    """The seed the module's model_config carries (ppo_config puts it there)."""
    if not isinstance(model_config, dict) or "seed" not in model_config:
        raise ValueError("the SosRLModule's model_config needs the run's seed")
    return int(model_config["seed"])


def module_class() -> type:
    """The RLModule class (defined lazily: RLlib is imported only for --engine rllib)."""
    from ray.rllib.core.columns import Columns
    from ray.rllib.core.rl_module.apis import ValueFunctionAPI
    from ray.rllib.core.rl_module.torch import TorchRLModule

    class SosRLModule(TorchRLModule, ValueFunctionAPI):
        """``policy``: the PolicyNetwork; ``value_mlp`` and ``value_head``: the value branch on
        the policy's encoder features. Action distribution: RLlib's diagonal Gaussian of
        [mean, log_std] (TorchDiagGaussian, the default for a Box), as SB3's."""

        def setup(self) -> None:
            self.policy = build_without_rng(
                PolicyNetwork, network_arguments(self.observation_space)
            )
            layers: list[nn.Module] = []
            size = self.policy.encoder.out_dim
            for width in NET_ARCH:
                layers += [nn.Linear(size, width), nn.Tanh()]
                size = width
            self.value_mlp = nn.Sequential(*layers)
            self.value_head = nn.Linear(size, 1)
            sb3_initialise(
                self.policy,
                self.value_mlp,
                self.value_head,
                _seed_of(self.model_config),
            )

        def _features(self, batch: dict[str, Any]) -> torch.Tensor:
            obs = batch[Columns.OBS]
            return self.policy.encoder(
                obs["depth"],
                obs["target_vector"],
                obs["target_angle"],
                obs["prev_actions"],
                obs.get(MEMORY_KEY),
            )

        def _dist_inputs(self, features: torch.Tensor) -> torch.Tensor:
            mean = self.policy.action_mean(self.policy.policy_mlp(features))
            return torch.cat([mean, self.policy.log_std.expand_as(mean)], dim=-1)

        def _forward(self, batch: dict[str, Any], **kwargs: Any) -> dict[str, Any]:
            return {Columns.ACTION_DIST_INPUTS: self._dist_inputs(self._features(batch))}

        def _forward_train(self, batch: dict[str, Any], **kwargs: Any) -> dict[str, Any]:
            features = self._features(batch)
            return {
                Columns.ACTION_DIST_INPUTS: self._dist_inputs(features),
                Columns.EMBEDDINGS: features,
            }

        def compute_values(
            self, batch: dict[str, Any], embeddings: torch.Tensor | None = None
        ) -> torch.Tensor:
            if embeddings is None:
                embeddings = self._features(batch)
            return self.value_head(self.value_mlp(embeddings)).squeeze(-1)

    return SosRLModule


# -- the algorithm -----------------------------------------------------------------------------
ADAM_EPS = 1e-5
"""Adam's epsilon: SB3's for PPO (ActorCriticPolicy's optimizer_kwargs; torch's default is 1e-8,
RLlib's too)."""


def learner_class() -> type:
    """RLlib's PPO learner with SB3's Adam (eps ADAM_EPS); defined lazily, as module_class."""
    from ray.rllib.algorithms.ppo.torch.ppo_torch_learner import PPOTorchLearner

    class SosPPOLearner(PPOTorchLearner):
        def configure_optimizers_for_module(self, module_id: str, config: Any = None) -> None:
            if self._module is None:
                raise RuntimeError("the learner has no module yet")
            params = self.get_parameters(self._module[module_id])
            self.register_optimizer(
                module_id=module_id,
                optimizer=torch.optim.Adam(params, eps=ADAM_EPS),
                params=params,
                lr_or_lr_schedule=config.lr,
            )

    return SosPPOLearner


def envs_per_runner(config: TrainConfig, env_runners: int) -> int:
    """The envs each env runner steps (all of them with 0 runners: this process's); a
    SosBenchError when --envs is no multiple of --env-runners."""
    runners = max(1, env_runners)
    if config.envs % runners:
        raise SosBenchError(
            f"--envs {config.envs} does not split over --env-runners {env_runners}: "
            "give a multiple of the env runners"
        )
    return config.envs // runners


def ppo_config(config: TrainConfig, env_runners: int) -> Any:
    """RLlib's PPOConfig of ``config`` with ``env_runners`` remote env runners (0: the envs in
    this process), each stepping envs / env_runners of the config's envs."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    per_runner = envs_per_runner(config, env_runners)
    return (
        PPOConfig()
        .framework("torch")
        .environment(
            env=ENV_NAME,
            env_config={"train_config": config, "per_runner": per_runner, "run": uuid.uuid4().hex},
            clip_actions=True,  # SB3 clips the sampled actions to the Box, and so does this
            normalize_actions=False,
            disable_env_checking=True,
        )
        .env_runners(
            num_env_runners=env_runners,
            num_envs_per_env_runner=per_runner,
            rollout_fragment_length=config.n_steps,
            num_cpus_per_env_runner=1,
            # RLlib's default (60 s) drops the samples of a runner slower than that, and the
            # iteration trains on a short batch (seen on a loaded machine): wait for them all
            sample_timeout_s=None,
        )
        .learners(num_learners=0)
        .training(
            train_batch_size_per_learner=config.envs * config.n_steps,
            minibatch_size=config.batch_size,
            num_epochs=config.n_epochs,
            lr=config.learning_rate,
            gamma=0.99,
            lambda_=0.95,
            clip_param=0.2,
            vf_clip_param=float("inf"),
            vf_loss_coeff=0.5,
            entropy_coeff=0.0,
            use_kl_loss=False,
            kl_coeff=0.0,
            grad_clip=0.5,
            grad_clip_by="global_norm",
            learner_class=learner_class(),
        )
        .rl_module(
            rl_module_spec=RLModuleSpec(
                module_class=module_class(), model_config={"seed": config.seed}
            )
        )
        .debugging(seed=config.seed, log_level="CRITICAL")
        .fault_tolerance(restart_failed_env_runners=False, ignore_env_runner_failures=False)
    )


def start_ray(address: str | None, env_runners: int) -> bool:
    """Start a local Ray runtime (with as many CPUs as env runners if this machine has fewer,
    so that RLlib never waits for a CPU) or connect to ``address`` (else $RAY_ADDRESS);
    True when this call started it. A cluster with fewer CPUs than env runners is refused."""
    import ray

    address = address or os.environ.get("RAY_ADDRESS") or None
    if address:
        check_reachable(address)
    if ray.is_initialized():
        return False
    kwargs: dict[str, Any] = {
        "include_dashboard": False,
        "log_to_driver": False,
        "logging_level": "ERROR",
    }
    if address:
        kwargs["address"] = address
    else:
        kwargs["num_cpus"] = max(os.cpu_count() or 1, env_runners)
        # Ray starts its workers 15 nicer than the raylet: the env runners would yield to
        # every other process, the learner in this one included (SB3's envs are not niced)
        os.environ.setdefault("RAY_worker_niceness", "0")
    try:
        ray.init(**kwargs)
    # Ray raises a bare Exception for a local node that times out starting (an overloaded
    # machine), ConnectionError, ValueError or RuntimeError for an address it cannot use
    except Exception as err:
        where = address or "a local Ray runtime"
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise SosBenchError(f"cannot start or connect to {where}: {first}") from None
    cpus = int(ray.cluster_resources().get("CPU", 0))
    if cpus < env_runners:
        ray.shutdown()
        raise SosBenchError(
            f"the Ray cluster at {address} has {cpus} CPUs, fewer than --env-runners "
            f"{env_runners} (one CPU each)"
        )
    return True


def build_algorithm(config: TrainConfig, env_runners: int) -> Algorithm:
    """The PPO algorithm of ``config`` (its env runners started)."""
    from ray.tune.registry import register_env

    # RLlib logs a failed env runner's traceback (and its new-API-stack notice); the run
    # reports the failure itself, in one line
    logging.getLogger("ray.rllib").setLevel(logging.CRITICAL)
    register_env(ENV_NAME, make_env)
    return ppo_config(config, env_runners).build_algo()


def _stop(algorithm: Algorithm) -> None:
    """Stop the algorithm's env runners; remove the empty folder RLlib made for its logs
    (~/ray_results/DATE..., which sos-bench does not use: its logs are in the run folder)."""
    with contextlib.suppress(Exception):
        algorithm.stop()
    with contextlib.suppress(OSError):
        Path(algorithm.logdir).rmdir()


def _log_result(path: Path, steps: int, result: dict) -> None:
    """Append the learner's statistics of one iteration (losses, KL, entropy, ...) and RLlib's
    timers of sampling and of the update (sample_s, update_s: seconds, RLlib's EMA over the
    iterations, coefficient 0.01) to out/logs/learner.jsonl."""
    from ray.rllib.core import DEFAULT_MODULE_ID
    from ray.rllib.utils.metrics import (
        ENV_RUNNER_SAMPLING_TIMER,
        LEARNER_RESULTS,
        LEARNER_UPDATE_TIMER,
        TIMERS,
    )

    stats = result.get(LEARNER_RESULTS, {}).get(DEFAULT_MODULE_ID, {})
    row: dict[str, float] = {"timesteps": steps}
    timers = result.get(TIMERS, {})
    for name, key in (("sample_s", ENV_RUNNER_SAMPLING_TIMER), ("update_s", LEARNER_UPDATE_TIMER)):
        if isinstance(timers.get(key), (int, float)):
            row[name] = float(timers[key])
    row.update((k, float(v)) for k, v in stats.items() if isinstance(v, (int, float)))
    with open(path, "a") as f:
        f.write(json.dumps(row) + "\n")


def _learner(algorithm: Algorithm) -> Any:
    """The algorithm's local learner (num_learners=0: in this process)."""
    group = algorithm.learner_group
    learner = None if group is None else group._learner
    if learner is None:
        raise RuntimeError("the learner runs remotely; sos-bench trains with a local learner")
    return learner


def _runners(algorithm: Algorithm) -> Any:
    """The algorithm's env runner group."""
    if algorithm.env_runner_group is None:
        raise RuntimeError("the algorithm has no env runners")
    return algorithm.env_runner_group


def _sync_weights(algorithm: Algorithm) -> None:
    """Send the learner's weights to the env runners."""
    _runners(algorithm).sync_weights(from_worker_or_learner_group=algorithm.learner_group)


def rllib_module(algorithm: Algorithm) -> Any:
    """The learner's SosRLModule (the one whose weights are trained)."""
    from ray.rllib.core import DEFAULT_MODULE_ID

    return _learner(algorithm).module[DEFAULT_MODULE_ID]


def export_policy(algorithm: Algorithm, path: Path, steps: int) -> None:
    """Save the module's PolicyNetwork (the policy part) as a network file."""
    network = rllib_module(algorithm).policy
    network.num_timesteps = int(steps)
    network.save(path)


def save_checkpoint(algorithm: Algorithm, out: Path, steps: int) -> Path:
    """Write out/checkpoints/step_N.zip (RLlib's checkpoint folder and the MARKER, zipped,
    atomically) and out/policy.pt."""
    ckpt_dir = out / "checkpoints"
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    path = ckpt_dir / f"step_{steps:09d}.zip"
    with tempfile.TemporaryDirectory(dir=ckpt_dir) as tmp:
        folder = Path(tmp) / "rllib"
        algorithm.save_to_path(str(folder))
        (folder / MARKER).write_text(json.dumps({"engine": "rllib", "num_timesteps": steps}))
        archive = Path(tmp) / "checkpoint.zip"
        with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
            for file in sorted(folder.rglob("*")):
                if file.is_file():
                    zf.write(file, file.relative_to(folder))
        archive.replace(path)
    export_policy(algorithm, out / "policy.pt", steps)
    return path


def restore_checkpoint(algorithm: Algorithm, path: Path, learning_rate: float) -> int:
    """Load the zipped checkpoint at ``path`` into ``algorithm`` (at ``learning_rate``, given
    now, as the SB3 path does); returns its step count. An SB3 checkpoint is refused."""
    with tempfile.TemporaryDirectory() as tmp:
        try:
            with zipfile.ZipFile(path) as zf:
                names = set(zf.namelist())
                if MARKER not in names:
                    raise SosBenchError(
                        f"{path}: a stable-baselines3 checkpoint; resume this run with --engine sb3"
                    )
                zf.extractall(tmp)
        except zipfile.BadZipFile as err:
            raise SosBenchError(f"{path}: not a checkpoint ({err})") from None
        steps = int(json.loads((Path(tmp) / MARKER).read_text())["num_timesteps"])
        algorithm.restore_from_path(tmp)
    learner = _learner(algorithm)
    for optimizer in learner._optimizer_parameters:
        learner._set_optimizer_lr(optimizer, learning_rate)
    _sync_weights(algorithm)
    return steps


def warm_start(algorithm: Algorithm, init: Path) -> None:
    """Copy a PolicyNetwork file's weights into the module's policy part (train.load_grown:
    a network that gains a memory starts acting as the file's did); the value branch keeps its
    fresh weights, as the SB3 path does with a .pt. SB3 checkpoints (.zip) are refused."""
    if init.suffix != ".pt":
        raise SosBenchError(f"{init}: --engine rllib warm-starts from a policy file (.pt)")
    source = PolicyNetwork.load(init)
    try:
        load_grown(rllib_module(algorithm).policy, source.state_dict())
    except (RuntimeError, ValueError, KeyError) as exc:
        raise SosBenchError(
            f"{init}: cannot warm-start from it (another network or observation size?): {exc}"
        ) from None
    _sync_weights(algorithm)


def cap_action_std(algorithm: Algorithm, max_std: float) -> None:
    """Clamp the learner's log-stds at log(max_std) and send the weights to the env runners
    (before every rollout, as train.cap_action_std in the SB3 path)."""
    with torch.no_grad():
        rllib_module(algorithm).policy.log_std.clamp_(max=math.log(max_std))
    _sync_weights(algorithm)


def _record_curve(curve: LearningCurve, episodes: list, steps: int, rate: float) -> None:
    """Add the finished episodes to the curve's windows and write its row at ``steps``."""
    for ret, length, success, collision in episodes:
        curve.rewards.append(ret)
        curve.lengths.append(length)
        curve.success.append(success)
        curve.collision.append(collision)
        curve.episodes += 1
    curve.bar.update(max(0, min(steps, int(curve.bar.total or steps)) - int(curve.bar.n)))
    if not curve.rewards:
        return
    curve.write_row(steps, rate, time.time())
    curve.bar.set_postfix(sr=f"{np.mean(curve.success):.2f}", rew=f"{np.mean(curve.rewards):.1f}")


def _sampled_steps(result: dict) -> int:
    """The env steps an iteration sampled; 0 where RLlib reports none (NaN: no runner
    returned samples)."""
    from ray.rllib.utils.metrics import ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED

    value = float(result.get(ENV_RUNNER_RESULTS, {}).get(NUM_ENV_STEPS_SAMPLED, 0))
    return int(value) if math.isfinite(value) else 0


def _runner_error(err: BaseException) -> str:
    """One line: the env runner's own exception where Ray carries it."""
    cause = getattr(err, "cause", None)
    inner = cause if isinstance(cause, BaseException) else err
    while inner.__cause__ is not None and not str(inner).strip():
        inner = inner.__cause__
    text = str(inner).strip().splitlines()
    return f"{type(inner).__name__}: {text[-1] if text else ''}".rstrip(": ")


def _died(err: BaseException, algorithm: Algorithm, out: Path, steps: int) -> EnvRunnerDied:
    """The error of a run whose env runner failed, after a checkpoint at ``steps``."""
    return _stopped(f"an env runner failed ({_runner_error(err)})", algorithm, out, steps)


def _stopped(reason: str, algorithm: Algorithm, out: Path, steps: int) -> EnvRunnerDied:
    """The error of a run that cannot go on for ``reason``, after a checkpoint at ``steps``."""
    path = save_checkpoint(algorithm, out, steps)
    return EnvRunnerDied(
        f"{reason}; saved {path}: continue with the same command and --resume", path
    )


def train_rllib(
    config: TrainConfig,
    out: Path,
    *,
    env_runners: int = 2,
    ray_address: str | None = None,
    resume: bool = False,
) -> Path:
    """Train PPO with RLlib as ``config`` says into the run folder ``out`` (locked for the run,
    as train.train_ppo); returns out/policy.pt. ``resume``: continue from the newest
    checkpoint (``train.resumed_config``)."""
    envs_per_runner(config, env_runners)  # before any work
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with RunLock(out):
        return _train_locked(config, out, env_runners, ray_address, resume)


def _train_locked(
    config: TrainConfig, out: Path, env_runners: int, address: str | None, resume: bool
) -> Path:
    import ray
    from ray.exceptions import RayError

    torch.set_num_threads(int(config.torch_threads))
    earlier = None
    if resume:
        config, earlier = resumed_config(config, out, engine="rllib")
    started = start_ray(address, env_runners)  # an address that does not answer: now
    algorithm = None
    curve = None
    try:
        record = config.record(earlier_init=None if earlier is None else earlier.get("init"))
        record["engine"] = "rllib"
        record["env_runners"] = int(env_runners)
        (out / "config.json").write_text(json.dumps(record, indent=2) + "\n")
        try:
            algorithm = build_algorithm(config, env_runners)
        except RayError as err:
            raise SosBenchError(f"an env runner failed to start ({_runner_error(err)})") from None
        (out / "logs").mkdir(exist_ok=True)
        ckpt = latest_checkpoint(out) if resume else None
        steps = 0 if ckpt is None else restore_checkpoint(algorithm, ckpt, config.learning_rate)
        if ckpt is None and config.init is not None:
            warm_start(algorithm, Path(config.init))
        curve = LearningCurve(out / "learning_curve.csv", config.steps, steps)
        last_ckpt = steps - steps % config.checkpoint_every
        try:
            with sigterm_stops_training():
                while steps < config.steps:
                    if config.max_action_std is not None:
                        cap_action_std(algorithm, config.max_action_std)
                    t0 = time.time()
                    try:
                        result = algorithm.train()
                    except RayError as err:
                        raise _died(err, algorithm, out, steps) from None
                    sampled = _sampled_steps(result)
                    if sampled == 0:
                        reason = "an RLlib iteration sampled no env steps"
                        raise _stopped(reason, algorithm, out, steps) from None
                    steps += sampled
                    _log_result(out / "logs" / "learner.jsonl", steps, result)
                    try:
                        parts = _runners(algorithm).foreach_env_runner(take_finished)
                    except RayError as err:
                        raise _died(err, algorithm, out, steps) from None
                    episodes = [episode for part in parts for episode in part]
                    _record_curve(curve, episodes, steps, sampled / max(time.time() - t0, 1e-9))
                    if steps - last_ckpt >= config.checkpoint_every:
                        save_checkpoint(algorithm, out, steps)
                        last_ckpt = steps - steps % config.checkpoint_every
        except KeyboardInterrupt:
            raise TrainingStopped(save_checkpoint(algorithm, out, steps)) from None
        save_checkpoint(algorithm, out, steps)
    finally:
        if curve is not None:
            curve.close()
        if algorithm is not None:
            _stop(algorithm)
        if started:
            ray.shutdown()
    return out / "policy.pt"
