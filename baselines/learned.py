"""A policy trained with `sos-bench train`, loaded with torch alone (no stable-baselines3).

    sos-bench evaluate --policy baselines/learned.py:LearnedPolicy --policy-arg weights=RUN/policy.pt ...

The file holds the policy part of the PPO network (features, policy MLP, action head and the
Gaussian's log standard deviations) as exported by sos_bench.train.export_policy. The action is
the Gaussian's mean, clipped to the action box (``deterministic=True``, the default), or, with
``--policy-arg deterministic=false``, a sample from the Gaussian drawn from the episode's seed,
clipped the same way (as stable-baselines3 does while training, and as habitat-lab evaluates
DD-PPO).
"""

from pathlib import Path

import numpy as np


class LearnedPolicy:
    name = "Learned (PPO)"

    deterministic = True

    batch_size = 32

    def __init__(self, weights: str, name: str | None = None, threads: int = 1,
                 deterministic: bool | None = None, batch_size: int | None = None):
        import torch
        from torch import nn

        # one thread: evaluation runs one process per core, and batch-1 inference gains nothing
        torch.set_num_threads(int(threads))

        from sos_bench.train import NETWORK, _torch_modules

        path = Path(weights)
        self.weights_path = path
        if not path.exists():
            raise FileNotFoundError(f"weights file {path} not found; train one with "
                                    "`sos-bench train ... --out RUN` (it writes RUN/policy.pt)")
        payload = torch.load(path, map_location="cpu", weights_only=False)
        _, _, Features = _torch_modules()
        h, w = payload["depth_resolution"]
        self.depth_resolution = (h, w)
        self.features = Features((h, w), payload["max_depth"])
        layers, size = [], self.features.out_dim
        for width in payload["network"]["net_arch"]:
            layers += [nn.Linear(size, width), nn.Tanh()]
            size = width
        self.policy_net = nn.Sequential(*layers)
        self.action_net = nn.Linear(size, 3)
        state = payload["state_dict"]
        self.features.load_state_dict({k[len("features_extractor.features."):]: v
                                       for k, v in state.items()
                                       if k.startswith("features_extractor.features.")})
        self.policy_net.load_state_dict({k[len("mlp_extractor.policy_net."):]: v
                                         for k, v in state.items()
                                         if k.startswith("mlp_extractor.policy_net.")})
        self.action_net.load_state_dict({k[len("action_net."):]: v for k, v in state.items()
                                         if k.startswith("action_net.")})
        for module in (self.features, self.policy_net, self.action_net):
            module.eval()
        self._torch = torch
        if name:
            self.name = name
        if deterministic is not None:
            if not isinstance(deterministic, bool):
                raise ValueError(f"deterministic must be true or false, got {deterministic!r}")
            self.deterministic = deterministic
        self.log_std = state.get("log_std")
        if not self.deterministic and self.log_std is None:
            raise ValueError(f"{path} has no log_std (exported by an older sos-bench); it can "
                             "only act deterministically (deterministic=true)")
        self._rngs: dict[int, np.random.Generator] = {}
        if batch_size is not None:
            self.batch_size = batch_size  # 1: evaluate calls it per episode (same results)
        self.num_timesteps = int(payload.get("num_timesteps", 0))

    def reset(self, *, seed: int, slot: int = 0) -> None:
        self._rngs[slot] = np.random.default_rng(seed)

    def _mean_actions(self, depth, vec, ang, prev):
        """The Gaussian's means [N, 3], each row the same bits as a batch of one: the first two
        convolutions run batched (their kernels round a row alike whatever the batch); the
        third and the linear layers round by batch size, so they run one row at a time."""
        t, f = self._torch, self.features
        linear, relu, conv = t.nn.functional.linear, t.relu, t.nn.functional.conv2d
        x = f.cnn[:4]((depth.float() / f.max_depth).unsqueeze(1))
        c3, head = f.cnn[4], f.cnn_head[0]
        lv, la, lp = f.vector[0], f.angle[0], f.actions[0]
        mlp = [m for m in self.policy_net if isinstance(m, t.nn.Linear)]
        vec, ang = vec.float() / 5.0, ang.float() / np.pi
        prev = prev.float().reshape(len(depth), 9)
        rows = []
        for i in range(len(x)):
            image = relu(conv(x[i:i + 1], c3.weight, c3.bias, c3.stride)).flatten(1)
            h = t.cat([relu(linear(image, head.weight, head.bias)),
                       relu(linear(vec[i:i + 1], lv.weight, lv.bias)),
                       relu(linear(ang[i:i + 1], la.weight, la.bias)),
                       relu(linear(prev[i:i + 1], lp.weight, lp.bias))], dim=1)
            for layer in mlp:
                h = t.tanh(linear(h, layer.weight, layer.bias))
            rows.append(linear(h, self.action_net.weight, self.action_net.bias))
        return t.cat(rows)

    def act_batch(self, obs_list, slots) -> np.ndarray:
        t = self._torch
        with t.no_grad():
            depth = t.as_tensor(np.stack([o["depth"] for o in obs_list]))
            vec = t.as_tensor(np.stack([o["target_vector"] for o in obs_list]))
            ang = t.as_tensor(np.array([[float(np.ravel(o["target_angle"])[0])] for o in obs_list]))
            prev = t.as_tensor(np.stack([o["prev_actions"] for o in obs_list]))
            mean = self._mean_actions(depth, vec, ang, prev)
        action = mean.numpy().astype(np.float64)
        if not self.deterministic:
            std = np.exp(self.log_std.numpy().astype(np.float64))
            for row, slot in zip(action, slots):
                rng = self._rngs.setdefault(slot, np.random.default_rng(0))
                row += std * rng.standard_normal(3)
        return np.clip(action, [0.0, 0.0, -1.0], [1.0, 1.0, 1.0])

    def act(self, obs) -> np.ndarray:
        return self.act_batch([obs], [0])[0]


WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"


class SosPolicy(LearnedPolicy):
    """The paper's method: PPO with the inspection reward (`sos-bench train --task inspection`);
    the shipped weights and how they were trained: docs/training.md."""

    name = "SOS (PPO, inspection reward)"

    def __init__(self, weights: str | None = None, deterministic: bool | None = None,
                 batch_size: int | None = None):
        super().__init__(weights or str(WEIGHTS_DIR / "sos.pt"), deterministic=deterministic,
                         batch_size=batch_size)


class DDPPOPolicy(LearnedPolicy):
    """DD-PPO-style point-goal navigation: PPO with habitat's PointNav reward, trained like
    habitat's DD-PPO with sliding along walls (`sos-bench train --task pointnav --mode cs`),
    scored like any policy (its episodes end when the target is visible)."""

    name = "DD-PPO-style point-goal (PPO)"
    deterministic = False  # sampled actions, as habitat-lab evaluates DD-PPO (and better on val)

    def __init__(self, weights: str | None = None, deterministic: bool | None = None,
                 batch_size: int | None = None):
        super().__init__(weights or str(WEIGHTS_DIR / "ddppo.pt"), deterministic=deterministic,
                         batch_size=batch_size)
