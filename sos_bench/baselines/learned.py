"""A policy trained with `sos-bench train`, loaded with torch alone (no stable-baselines3).

    sos-bench evaluate --policy sos_bench.baselines.learned:LearnedPolicy \
        --policy-arg weights=RUN/policy.pt ...

The file is a network file of sos_bench.learn.network (PolicyNetwork.save: the policy part of the
PPO network, with its constructor arguments), as `sos-bench train` exports it. The action is
the Gaussian's mean, clipped to the action box (``deterministic=True``, the default), or, with
``--policy-arg deterministic=false``, a sample from the Gaussian drawn from the episode's seed,
clipped the same way (as stable-baselines3 does while training, and as habitat-lab evaluates
DD-PPO). A network trained with `sos-bench train --memory N` also reads its egocentric memory,
which the policy builds per episode from the observations (sos_bench.memory), as in training.
"""

from pathlib import Path

import numpy as np

from sos_bench.errors import WeightsFileError
from sos_bench.learn import require_learn_extra
from sos_bench.learn.runs import run_config_of, training_summary
from sos_bench.memory import MemoryBatch

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"

IN_THE_WHEEL = ("sos", "sos-v1", "ddppo")
"""The aliases whose weights (WEIGHTS_DIR/ALIAS.pt, with ALIAS-config.json and
ALIAS-learning_curve.csv) the wheel ships (pyproject.toml's package-data lists the same files);
the superseded versions' weights are in the repository's clone only."""

SUPERSEDED_SHA256 = {
    "sos-v2.pt": "fef65c422f205f9ea45813a83fa3e7a3f92529276f6bfc436b47a7f7e428016b",
    "ddppo-v1.pt": "b56685abaafb4daf5ea6117677d66351cdb4141a96b74825d176c360890c088a",
    "ddppo-v2.pt": "95dd2d9a26f1696fcc49e9611254265e74b74ccdbde8c7f521f23dd311589d6c",
    "ddppo-v3.pt": "9b60d97f6eaaab5a15d6fb0fdb9b131f386068e19fe74dc863061917cad60728",
    "ddppo-v4.pt": "3f4bc5fc1eac3b3b7d18a2492b346214f376ccc5ba6d204cf2afb0379bf605e5",
}
"""The digests of the weights outside the wheel (they never change): given by path from the
clone to an installed wheel's alias, they are still that alias's own weights, not custom ones."""


def not_installed(file: str) -> str:
    """The one-line error for a shipped weights file missing from this installation: in an
    installed wheel, the superseded versions' weights (only in the repository's clone)."""
    alias = Path(file).stem
    shipped = ", ".join(IN_THE_WHEEL[:-1]) + f" and {IN_THE_WHEEL[-1]}"
    return (
        f"{alias}: its weights {file} are not in this installation (the wheel ships those of "
        f"{shipped} only); they are in the repository's clone, "
        f"sos_bench/baselines/weights/{file}: load them with --policy {alias} "
        f"--policy-arg weights=PATH/TO/{file}"
    )


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or a.samefile(b)
    except OSError:
        return False


class LearnedPolicy:
    name = "Learned (PPO)"

    deterministic = True

    batch_size = 32

    default_weights: str | None = None
    """A shipped weights file (in WEIGHTS_DIR) used when no ``weights`` is given."""

    def __init__(
        self,
        weights: str | None = None,
        name: str | None = None,
        threads: int = 1,
        deterministic: bool | None = None,
        batch_size: int | None = None,
    ):
        require_learn_extra("a learned policy", modules=("torch",))
        import torch

        from sos_bench.learn.network import PolicyNetwork

        # one thread: evaluation runs one process per core, and batch-1 inference gains nothing
        torch.set_num_threads(int(threads))
        shipped = None if self.default_weights is None else WEIGHTS_DIR / self.default_weights
        if weights is None:
            if shipped is None:
                raise ValueError("weights is required: --policy-arg weights=RUN/policy.pt")
            weights = str(shipped)
            if not Path(weights).is_file():
                raise WeightsFileError(not_installed(str(self.default_weights)))
        self.weights_path = Path(weights)
        if not name and not self._own_weights(self.weights_path, shipped):
            # a row of other weights must not read like the shipped policy's row
            from sos_bench.episodes.io import file_sha256

            self.name = f"{self.name} (custom weights {file_sha256(self.weights_path)[:12]})"
        self.network = PolicyNetwork.load(self.weights_path)
        self.depth_resolution = self.network.depth_resolution
        self._torch = torch
        if name:
            self.name = name
        if deterministic is not None:
            if not isinstance(deterministic, bool):
                raise ValueError(f"deterministic must be true or false, got {deterministic!r}")
            self.deterministic = deterministic
        self.log_std = self.network.log_std.detach()
        self._rngs: dict[int, np.random.Generator] = {}
        if batch_size is not None:
            self.batch_size = batch_size  # 1: evaluate calls it per episode (same results)
        self.num_timesteps = self.network.num_timesteps
        self.memory: MemoryBatch | None = None
        """The egocentric memories of the slots' episodes, updated together (a network
        trained with memory)."""
        if self.network.memory_cells:
            self.memory = MemoryBatch(
                self.network.memory_cells,
                channels=self.network.memory_channels,
                # room for the slots evaluate uses (a bad batch_size is its to name)
                slots=self.batch_size if isinstance(self.batch_size, int) else 1,
            )
        config = run_config_of(self.weights_path)
        self.training = None if config is None else training_summary(config, self.num_timesteps)

    def _own_weights(self, path: Path, shipped: Path | None) -> bool:
        """Whether ``path`` holds this alias's shipped weights: the file itself, or (outside
        the wheel) a file with their recorded digest."""
        if shipped is None:
            return False
        if _same_file(path, shipped):
            return True
        digest = SUPERSEDED_SHA256.get(str(self.default_weights))
        if digest is None or not path.is_file():
            return False
        from sos_bench.episodes.io import file_sha256

        return file_sha256(path) == digest

    def reset(self, *, seed: int, slot: int = 0) -> None:
        self._rngs[slot] = np.random.default_rng(seed)
        if self.memory is not None:
            self.memory.reset(slot)

    def act_batch(self, obs_list, slots) -> np.ndarray:
        t = self._torch
        with t.inference_mode():
            depth = t.as_tensor(np.stack([o["depth"] for o in obs_list]))
            vec = t.as_tensor(np.stack([o["target_vector"] for o in obs_list]))
            ang = t.as_tensor(np.array([[float(np.ravel(o["target_angle"])[0])] for o in obs_list]))
            prev = t.as_tensor(np.stack([o["prev_actions"] for o in obs_list]))
            memory = None
            if self.memory is not None:
                # each episode's memory, advanced by its observation, all in one update
                memory = t.as_tensor(self.memory.update(obs_list, list(slots)))
            mean = self.network.forward_each(depth, vec, ang, prev, memory)
        action = mean.numpy().astype(np.float64)
        if not self.deterministic:
            std = np.exp(self.log_std.numpy().astype(np.float64))
            for row, slot in zip(action, slots, strict=True):
                rng = self._rngs.setdefault(slot, np.random.default_rng(0))
                row += std * rng.standard_normal(3)
        return np.clip(action, [0.0, 0.0, -1.0], [1.0, 1.0, 1.0])

    def act(self, obs) -> np.ndarray:
        return self.act_batch([obs], [0])[0]


class SosPolicy(LearnedPolicy):
    """The paper's method: PPO with the inspection reward (`sos-bench train --task inspection`);
    the shipped weights read the egocentric memory of sos_bench.memory besides the paper's
    inputs (since `sos-v2`, which is the paper's reactive network); how they were trained:
    docs/training.md."""

    name = "SOS (PPO, inspection reward)"
    default_weights = "sos.pt"


class SosV2Policy(SosPolicy):
    """The second shipped `sos` (the paper's reactive network, 800k steps on sos-procedural-v2
    with randomised ceilings, warm-started from `sos-v1`), kept under the versioned alias
    `sos-v2`."""

    name = "SOS v2 (PPO, inspection reward; reactive)"
    default_weights = "sos-v2.pt"


class SosV1Policy(SosPolicy):
    """The first shipped `sos` (trained on sos-procedural-v1 only, one ceiling height), kept
    under the versioned alias `sos-v1` so that results made with it stay reproducible."""

    name = "SOS v1 (PPO, inspection reward; procedural v1)"
    default_weights = "sos-v1.pt"


class DDPPOPolicy(LearnedPolicy):
    """DD-PPO-style point-goal navigation: PPO with habitat's PointNav reward, trained like
    habitat's DD-PPO with sliding along walls (`sos-bench train --task pointnav --mode cs`),
    with a memory as DD-PPO has (ours: the egocentric map of sos_bench.memory, DD-PPO's an
    LSTM), scored like any policy (its episodes end when the target is visible)."""

    name = "DD-PPO-style point-goal (PPO)"
    deterministic = False  # sampled actions, as habitat-lab evaluates DD-PPO (and better on val)
    default_weights = "ddppo.pt"


class DDPPOV4Policy(DDPPOPolicy):
    """The fourth shipped `ddppo` (800k steps from `ddppo-v3` with the memory's bump channel and
    a collision penalty of 0.2, learning rate 1e-4), kept under the versioned alias `ddppo-v4`."""

    name = "DD-PPO-style point-goal v4 (PPO with memory, collision penalty)"
    default_weights = "ddppo-v4.pt"


class DDPPOV3Policy(DDPPOPolicy):
    """The third shipped `ddppo` (point-goal PPO with memory on sos-procedural-v2, 1.6M steps
    from `ddppo-v2`, without a collision penalty), kept under the versioned alias `ddppo-v3`."""

    name = "DD-PPO-style point-goal v3 (PPO with memory)"
    default_weights = "ddppo-v3.pt"


class DDPPOV2Policy(DDPPOPolicy):
    """The second shipped `ddppo` (point-goal PPO on sos-procedural-v2 from `sos`, 1.1M steps,
    without memory), kept under the versioned alias `ddppo-v2`."""

    name = "DD-PPO-style point-goal v2 (PPO; no memory)"
    default_weights = "ddppo-v2.pt"


class DDPPOV1Policy(DDPPOPolicy):
    """The first shipped `ddppo` (PPO from scratch on sos-procedural-v1, 1.5M steps), kept
    under the versioned alias `ddppo-v1` so that results made with it stay reproducible."""

    name = "DD-PPO-style point-goal v1 (PPO; procedural v1)"
    default_weights = "ddppo-v1.pt"
