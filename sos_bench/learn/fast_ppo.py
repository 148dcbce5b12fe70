"""PPO whose update is cheap on CPU, the same algorithm as stable-baselines3's ``PPO.train``.

``FastPPO`` is SB3's PPO with one method replaced: ``train()``, the update of a rollout. It is
SB3 2.x's ``PPO.train`` line for line (the same loss, clipping, advantage normalisation, gradient
clipping, epochs, minibatches and the same draws of numpy's global generator for the
minibatch order), with three changes of how, not what, it computes:

- the minibatches are indexed from the rollout buffer's arrays as torch views (one gather per
  minibatch), instead of a numpy gather and a copy into a new tensor for every key;
- the paper's CNN runs in the channels-last layout (``train_features``): oneDNN's backward of
  the first convolution (one input channel, 8 x 8 kernel, stride 4) is about 8 x cheaper in it,
  the whole CNN about 1.6 x. The parameters keep their layout (the weights are converted inside
  the forward pass, so their gradients flow back to them), so checkpoints and exports do not
  change; the features equal the stock ones within float rounding;
- the update runs on ``update_threads`` torch threads (collection, which waits for it, is idle)
  and puts the thread count back afterwards.

tests/test_fast_ppo.py checks that an update by ``FastPPO`` gives the parameters and losses of
SB3's ``PPO.train`` on the same rollout and seed (within float tolerance).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import DictRolloutBuffer
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.utils import explained_variance
from torch import nn

from ..memory import MEMORY_KEY
from .network import ACTION_SIZE, PREVIOUS_ACTIONS, ObservationEncoder

if TYPE_CHECKING:
    from collections.abc import Iterator

__all__ = ["FastPPO", "train_features"]

CHANNELS_LAST = torch.channels_last
Minibatch = tuple[
    dict[str, torch.Tensor], torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor
]
"""observations, actions, old values, old log-probabilities, advantages, returns"""


def train_features(encoder: ObservationEncoder, obs: dict[str, torch.Tensor]) -> torch.Tensor:
    """``encoder``'s features of the observations ``obs`` (its ``forward``, within float
    rounding), with the CNN in the channels-last layout: the cheap one for its backward pass on
    CPU. Differentiable in the encoder's parameters, whose layout it leaves as it is."""
    depth = obs["depth"]
    dtype = next(encoder.parameters()).dtype  # float32 in training (float64: a test reference)
    x = (depth.to(dtype) / encoder.max_depth).unsqueeze(1)
    x = x.to(memory_format=CHANNELS_LAST)
    for layer in encoder.cnn:
        if isinstance(layer, nn.Conv2d):
            weight = layer.weight.to(memory_format=CHANNELS_LAST)
            x = F.conv2d(x, weight, layer.bias, layer.stride, layer.padding)
        elif isinstance(layer, nn.ReLU):
            x = torch.relu_(x)  # in place: the convolution keeps its input, not its output
        elif isinstance(layer, nn.Flatten):
            x = x.flatten(1)  # (channel, row, column) order, as the stock layout gives
        else:
            raise TypeError(f"train_features knows no {type(layer).__name__} in the CNN")
    n = len(depth)
    parts = [
        encoder.cnn_head(x),
        encoder.vector(obs["target_vector"].to(dtype) / 5.0),
        encoder.angle(obs["target_angle"].to(dtype) / np.pi),
        encoder.actions(obs["prev_actions"].to(dtype).reshape(n, PREVIOUS_ACTIONS * ACTION_SIZE)),
    ]
    if encoder.memory is not None:
        parts.append(encoder.memory(obs[MEMORY_KEY].to(dtype).reshape(n, -1)))
    return torch.cat(parts, dim=1)


class FastPPO(PPO):
    """SB3's PPO with a cheaper ``train()`` (module docstring); ``update_threads``: torch
    threads during the update (None: the count set when it starts, as SB3 does). Everything
    else (collection, saving, loading) is SB3's: its checkpoints are PPO's."""

    def __init__(self, *args: Any, update_threads: int | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.update_threads = update_threads

    def _excluded_save_params(self) -> list[str]:
        # a setting of this process, not of the model: checkpoints stay PPO's
        return [*super()._excluded_save_params(), "update_threads"]

    def _encoder(self, policy: Any) -> ObservationEncoder | None:
        """The paper's encoder when ``policy`` shares it between actor and critic (the
        layout train_features knows), else None (the stock forward pass is used)."""
        if not isinstance(policy, ActorCriticPolicy) or not policy.share_features_extractor:
            return None
        features = getattr(policy.features_extractor, "features", None)
        return features if isinstance(features, ObservationEncoder) else None

    def _evaluate_actions(
        self, policy: ActorCriticPolicy, obs: dict[str, torch.Tensor], actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """``policy.evaluate_actions`` with the encoder's channels-last forward pass."""
        encoder = self._encoder(policy)
        if encoder is None:
            return policy.evaluate_actions(obs, actions)
        features = train_features(encoder, obs)
        latent_pi, latent_vf = policy.mlp_extractor(features)
        distribution = policy._get_action_dist_from_latent(latent_pi)
        log_prob = distribution.log_prob(actions)
        values = policy.value_net(latent_vf)
        return values, log_prob, distribution.entropy()

    def _minibatches(self, buffer: Any) -> Iterator[Minibatch]:
        """One epoch's minibatches of the rollout buffer ``buffer``: (observations, actions,
        old values, old log-probabilities, advantages, returns), in the order
        ``RolloutBuffer.get`` gives (the same ``np.random.permutation`` draw, the same in-place
        flattening)."""
        if not isinstance(buffer, DictRolloutBuffer):
            raise TypeError("FastPPO trains on Dict observations (the MultiInputPolicy)")
        if not buffer.full:
            raise RuntimeError("the rollout buffer is not full")
        size = buffer.buffer_size * buffer.n_envs
        indices = np.random.permutation(size)
        if not buffer.generator_ready:
            for key, obs in buffer.observations.items():
                buffer.observations[key] = buffer.swap_and_flatten(obs)
            for name in ("actions", "values", "log_probs", "advantages", "returns"):
                buffer.__dict__[name] = buffer.swap_and_flatten(buffer.__dict__[name])
            buffer.generator_ready = True
        observations = {key: torch.from_numpy(obs) for key, obs in buffer.observations.items()}
        rest = [
            torch.from_numpy(buffer.actions.astype(np.float32, copy=False)),
            *(
                torch.from_numpy(getattr(buffer, name).reshape(size))
                for name in ("values", "log_probs", "advantages", "returns")
            ),
        ]
        order = torch.from_numpy(indices)
        batch = self.batch_size or size
        for start in range(0, size, batch):
            index = order[start : start + batch]
            actions, values, log_probs, advantages, returns = (
                t.index_select(0, index) for t in rest
            )
            obs_batch = {key: obs.index_select(0, index) for key, obs in observations.items()}
            yield obs_batch, actions, values, log_probs, advantages, returns

    def train(self) -> None:
        """SB3's ``PPO.train`` (2.x), the same update; see the module docstring."""
        threads = torch.get_num_threads()
        if self.update_threads is not None:
            torch.set_num_threads(int(self.update_threads))
        try:
            self._train()
        finally:
            torch.set_num_threads(threads)

    def _train(self) -> None:
        self._update_learning_rate(self.policy.optimizer)
        stats = self._update(self.policy, self.rollout_buffer, self._current_progress_remaining)
        self._record(stats)

    def _update(self, policy: Any, buffer: Any, progress: float) -> dict[str, Any]:
        """PPO's update of ``policy`` (its optimizer's learning rate already set) on the full
        rollout buffer ``buffer`` at the training progress ``progress`` (SB3's
        ``_current_progress_remaining``); returns what ``_record`` logs. Touches no other
        state of the model than ``_n_updates`` (sos_bench.learn.appo runs it in a thread)."""
        policy.set_training_mode(True)
        clip_range = self.clip_range(progress)  # type: ignore[operator]
        clip_range_vf = None
        if self.clip_range_vf is not None:
            clip_range_vf = self.clip_range_vf(progress)  # type: ignore[operator]

        entropy_losses: list[float] = []
        pg_losses: list[float] = []
        value_losses: list[float] = []
        clip_fractions: list[float] = []
        approx_kl_divs: list[np.ndarray] = []
        continue_training = True
        loss = torch.zeros(())
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            for obs, actions, old_values, old_log_prob, advantages, returns in self._minibatches(
                buffer
            ):
                if isinstance(self.action_space, spaces.Discrete):
                    actions = actions.long().flatten()
                values, log_prob, entropy = self._evaluate_actions(policy, obs, actions)
                values = values.flatten()
                if self.normalize_advantage and len(advantages) > 1:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                ratio = torch.exp(log_prob - old_log_prob)
                policy_loss_1 = advantages * ratio
                policy_loss_2 = advantages * torch.clamp(ratio, 1 - clip_range, 1 + clip_range)
                policy_loss = -torch.min(policy_loss_1, policy_loss_2).mean()
                pg_losses.append(policy_loss.item())
                clip_fractions.append(
                    torch.mean((torch.abs(ratio - 1) > clip_range).float()).item()
                )
                if clip_range_vf is None:
                    values_pred = values
                else:
                    values_pred = old_values + torch.clamp(
                        values - old_values, -clip_range_vf, clip_range_vf
                    )
                value_loss = F.mse_loss(returns, values_pred)
                value_losses.append(value_loss.item())
                entropy_loss = -torch.mean(-log_prob) if entropy is None else -torch.mean(entropy)
                entropy_losses.append(entropy_loss.item())
                loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
                with torch.no_grad():
                    log_ratio = log_prob - old_log_prob
                    approx_kl_div = torch.mean((torch.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
                    approx_kl_divs.append(approx_kl_div)
                if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(
                            f"Early stopping at step {epoch} due to reaching max kl: "
                            f"{approx_kl_div:.2f}"
                        )
                    break
                policy.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(policy.parameters(), self.max_grad_norm)
                policy.optimizer.step()
            self._n_updates += 1
            if not continue_training:
                break

        stats: dict[str, Any] = {
            "train/entropy_loss": np.mean(entropy_losses),
            "train/policy_gradient_loss": np.mean(pg_losses),
            "train/value_loss": np.mean(value_losses),
            "train/approx_kl": np.mean(approx_kl_divs),
            "train/clip_fraction": np.mean(clip_fractions),
            "train/loss": loss.item(),
            "train/explained_variance": explained_variance(
                buffer.values.flatten(), buffer.returns.flatten()
            ),
        }
        if hasattr(policy, "log_std"):
            stats["train/std"] = torch.exp(policy.log_std).mean().item()
        stats["train/clip_range"] = clip_range
        if clip_range_vf is not None:
            stats["train/clip_range_vf"] = clip_range_vf
        return stats

    def _record(self, stats: dict[str, Any]) -> None:
        """Log an update's ``stats`` as SB3's ``PPO.train`` does (the same keys and order)."""
        record = self.logger.record
        for key, value in stats.items():
            if key == "train/clip_range":
                record("train/n_updates", self._n_updates, exclude="tensorboard")
            record(key, value)
