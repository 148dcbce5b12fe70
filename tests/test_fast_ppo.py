"""FastPPO (sos_bench.learn.fast_ppo): its update is SB3's PPO.train on the same rollout and
seed: bit for bit with the stock forward pass, within float rounding with the channels-last
one; its checkpoints are PPO's."""

import copy
import dataclasses
import os

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv

from sos_bench.learn import fast_ppo
from sos_bench.learn.fast_ppo import FastPPO, train_features
from sos_bench.learn.network import ObservationEncoder
from sos_bench.learn.train import ppo_policy_kwargs

ENVS, N_STEPS, BATCH, EPOCHS = 2, 64, 32, 2


class NoiseEnv(gym.Env):
    """Observations of SosEnv's spaces (64 x 64 depth, optionally the memory [3, 6, 6]) drawn
    from a seeded generator, random rewards and ends: a rollout to update on."""

    def __init__(self, memory: bool, seed: int) -> None:
        keys = {
            "depth": spaces.Box(0, 10, (64, 64), np.float32),
            "target_vector": spaces.Box(-50, 50, (2,), np.float32),
            "target_angle": spaces.Box(-np.pi, np.pi, (1,), np.float32),
            "prev_actions": spaces.Box(-1, 1, (3, 3), np.float32),
        }
        if memory:
            keys["memory"] = spaces.Box(0, 1, (3, 6, 6), np.float32)
        self.observation_space = spaces.Dict(keys)
        self.action_space = spaces.Box(-1, 1, (3,), np.float32)
        self.rng = np.random.default_rng(seed)

    def _obs(self) -> dict:
        return {
            k: self.rng.uniform(s.low, s.high).astype(np.float32)
            for k, s in self.observation_space.spaces.items()
        }

    def reset(self, seed=None, options=None):
        return self._obs(), {}

    def step(self, action):
        # the reward depends on the observation, so that the gradients carry a signal
        obs = self._obs()
        reward = float(obs["depth"][20:40, 20:40].mean() - 5 + action[0])
        return obs, reward, bool(self.rng.random() < 0.05), False, {}


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    # several threads on the shared cores of CI make these small products slow
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module", params=[False, True], ids=["no memory", "memory"])
def rollout(request, one_thread):
    """(a FastPPO model with a collected rollout, its policy's and optimiser's state)."""
    return _model(request.param)


def _model(memory: bool):
    """A model with a collected rollout, and its policy's and optimiser's state."""
    venv = DummyVecEnv([lambda i=i: NoiseEnv(memory, i) for i in range(ENVS)])
    model = FastPPO(
        "MultiInputPolicy",
        venv,
        n_steps=N_STEPS,
        batch_size=BATCH,
        n_epochs=EPOCHS,
        seed=0,
        device="cpu",
        policy_kwargs=ppo_policy_kwargs(),
    )
    model.set_logger(configure(None, []))
    _, callback = model._setup_learn(N_STEPS * ENVS, None)
    callback.on_training_start(locals(), globals())
    model.collect_rollouts(venv, callback, model.rollout_buffer, n_rollout_steps=N_STEPS)
    state = copy.deepcopy((model.policy.state_dict(), model.policy.optimizer.state_dict()))
    return model, state


def _update(model, state, train) -> tuple[dict, dict]:
    """The parameters and logged losses after ``train(model)`` from ``state`` (numpy's global
    generator, which draws the minibatches, seeded alike)."""
    model.policy.load_state_dict(state[0])
    model.policy.optimizer.load_state_dict(state[1])
    model.logger.name_to_value.clear()
    model._n_updates = 0
    np.random.seed(11)
    train(model)
    params = {k: v.clone() for k, v in model.policy.state_dict().items()}
    return params, dict(model.logger.name_to_value)


def _stock_features(encoder, obs):
    return encoder(
        obs["depth"],
        obs["target_vector"],
        obs["target_angle"],
        obs["prev_actions"],
        obs.get("memory"),
    )


def test_the_update_with_the_stock_forward_pass_is_ppo_train_bit_for_bit(rollout, monkeypatch):
    # the minibatch order, the buffer's arrays, the loss, the clipping, the optimiser step
    model, state = rollout
    stock, stock_log = _update(model, state, PPO.train)
    monkeypatch.setattr(fast_ppo, "train_features", _stock_features)
    fast, fast_log = _update(model, state, FastPPO.train)
    assert any(not torch.equal(stock[k], state[0][k]) for k in stock)  # it did update
    assert all(torch.equal(stock[k], fast[k]) for k in stock)
    assert stock_log.keys() == fast_log.keys()
    assert all(np.array_equal(stock_log[k], fast_log[k]) for k in stock_log)


@pytest.mark.parametrize("memory", [False, True])
def test_the_channels_last_features_and_gradients_are_the_stock_ones(memory):
    torch.manual_seed(2)
    encoder = ObservationEncoder((64, 64), 10.0, memory_cells=6 if memory else 0, memory_channels=3)
    env = NoiseEnv(memory, 0)
    obs = [env._obs() for _ in range(48)]
    batch = {k: torch.from_numpy(np.stack([o[k] for o in obs])) for k in obs[0]}
    weights = torch.randn(48, encoder.out_dim, dtype=torch.float64)

    def features_and_gradients(net, features):
        net.zero_grad()
        y = features(net, batch)
        (y.double() * weights).sum().backward()
        return y.detach().double(), [p.grad.double() for p in net.parameters()]

    exact = features_and_gradients(copy.deepcopy(encoder).double(), train_features)
    for features in (_stock_features, train_features):
        y, grads = features_and_gradients(encoder, features)
        assert torch.allclose(y, exact[0], rtol=1e-5, atol=1e-6)
        for g, e in zip(grads, exact[1], strict=True):
            # float32's rounding of sums of thousands of products (relative to the gradient)
            assert torch.linalg.norm(g - e) <= 1e-4 * torch.linalg.norm(e) + 1e-7


def test_the_fast_update_is_ppo_train_within_float_rounding(rollout):
    model, state = rollout
    stock, stock_log = _update(model, state, PPO.train)
    fast, fast_log = _update(model, state, FastPPO.train)
    for k in ("train/policy_gradient_loss", "train/value_loss", "train/entropy_loss"):
        assert fast_log[k] == pytest.approx(stock_log[k], rel=1e-3, abs=1e-6), k
    for k, p in stock.items():
        moved = torch.linalg.norm(p - state[0][k])
        assert torch.linalg.norm(fast[k] - p) <= 0.05 * moved + 1e-6, k


def test_the_update_threads_are_set_for_the_update_only_and_not_saved(
    rollout, tmp_path, monkeypatch
):
    model, _ = rollout
    monkeypatch.setattr(model, "update_threads", 2)
    seen = []
    monkeypatch.setattr(FastPPO, "_train", lambda self: seen.append(torch.get_num_threads()))
    before = torch.get_num_threads()
    model.train()
    assert seen == [2] and torch.get_num_threads() == before
    model.save(tmp_path / "model.zip")
    loaded = PPO.load(tmp_path / "model.zip", device="cpu")
    assert not hasattr(loaded, "update_threads")
    assert all(
        torch.equal(a, b)
        for a, b in zip(
            loaded.policy.state_dict().values(), model.policy.state_dict().values(), strict=True
        )
    )


def test_training_builds_a_fast_ppo_with_the_configs_update_threads(tmp_path, monkeypatch):
    from sos_bench.datasets import load_recipe
    from sos_bench.learn.config import TrainConfig
    from sos_bench.learn.train import ppo_model

    split = load_recipe("sos-procedural-v1").split("test").committed_path
    config = TrainConfig("inspection", 512, envs=2, episodes=split, update_threads=3)
    venv = DummyVecEnv([lambda i=i: NoiseEnv(False, i) for i in range(2)])
    model = ppo_model(config, venv, None)
    assert isinstance(model, FastPPO) and model.update_threads == 3
    model.save(tmp_path / "step.zip")
    resumed = ppo_model(dataclasses.replace(config, update_threads=1), venv, tmp_path / "step.zip")
    assert isinstance(resumed, FastPPO) and resumed.update_threads == 1
    assert "update_threads" not in config.record()
    with pytest.raises(ValueError, match="update_threads must be >= 1"):
        dataclasses.replace(config, update_threads=0)
    # by default: two threads on two cores (OMP_NUM_THREADS's count where set: the suite sets
    # 1, tests/conftest.py), never fewer than collection's
    default = dataclasses.replace(config, update_threads=None)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert default.learner_threads == min(2, os.cpu_count() or 1)
    assert dataclasses.replace(default, torch_threads=4).learner_threads == 4
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert default.learner_threads == 3
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert default.learner_threads == 1
