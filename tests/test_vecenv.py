"""SosVecEnv (batched stepping) against DummyVecEnv over the same envs: the same bits."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from sos_bench.datasets import load_recipe
from sos_bench.learn.envs import SosEnv
from sos_bench.learn.vecenv import SosVecEnv

TEST_SPLIT = str(load_recipe("sos-procedural-v1").split("test").committed_path)


def _factories(task: str, n: int):
    def make(k):
        return lambda: SosEnv(
            TEST_SPLIT,
            task=task,
            mode=("cs", "cns", "ncns")[k % 3],
            depth_resolution=(24, 32),
            max_steps=12,
        )

    return [make(k) for k in range(n)]


def _same(a, b, where: str) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            _same(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), where
    else:
        assert a == b and type(a) is type(b), where


@pytest.mark.parametrize("task", ["inspection", "pointnav"])
def test_batched_vec_env_matches_dummy_vec_env_bit_for_bit(task):
    n, steps = 5, 40
    dummy, batched = DummyVecEnv(_factories(task, n)), SosVecEnv(_factories(task, n))
    for venv in (dummy, batched):
        venv.seed(7)
    _same(dummy.reset(), batched.reset(), "reset")
    _same(dummy.reset_infos, batched.reset_infos, "reset_infos")
    rng = np.random.default_rng(0)
    resets = 0
    for step in range(steps):
        actions = rng.uniform([0, 0, -1], [1, 1, 1], size=(n, 3)).astype(np.float32)
        actions[rng.random(n) < 0.6, 0] = 0.0
        out_d, out_b = dummy.step(actions), batched.step(actions)
        for name, a, b in zip(("obs", "rewards", "dones", "infos"), out_d, out_b, strict=True):
            if name == "infos":
                for k, (ia, ib) in enumerate(zip(a, b, strict=True)):
                    _same(ia, ib, f"step {step} info {k}")
            else:
                _same(a, b, f"step {step} {name}")
        resets += int(out_d[2].sum())
    assert resets >= n  # episodes ended (max_steps 12) and were replaced mid-run


def test_sos_vec_env_refuses_wrapped_envs():
    import gymnasium as gym

    import sos_bench.learn.envs  # noqa: F401

    with pytest.raises(TypeError, match="SosEnv"):
        SosVecEnv([lambda: gym.make("sos/Inspection-v1", episodes=TEST_SPLIT)])
