"""SosVecEnv (batched stepping) and SosProcessVecEnv (worker processes, shared memory) against
DummyVecEnv over the same envs: the same bits, auto-resets and seeding included."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from sos_bench.datasets import load_recipe
from sos_bench.learn.envs import SosEnv
from sos_bench.learn.vecenv import SosProcessVecEnv, SosVecEnv

TEST_SPLIT = str(load_recipe("sos-procedural-v1").split("test").committed_path)


def _factories(task: str, n: int, memory_cells: int = 0):
    def make(k):
        return lambda: SosEnv(
            TEST_SPLIT,
            task=task,
            mode=("cs", "cns", "ncns")[k % 3],
            depth_resolution=(24, 32),
            max_steps=12,
            memory_cells=memory_cells,
        )

    return [make(k) for k in range(n)]


def _same(a, b, where: str) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            _same(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{k}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), where
    else:
        assert a == b and type(a) is type(b), where


def _vec_env(kind: str, factories: list):
    if kind == "batched":
        return SosVecEnv(factories)
    return SosProcessVecEnv(factories, workers=int(kind.split("-")[0]))


@pytest.mark.parametrize(
    ("task", "kind", "memory_cells"),
    [
        ("inspection", "batched", 0),
        ("pointnav", "batched", 0),
        ("inspection", "1-worker", 0),
        ("inspection", "2-workers", 0),
        ("pointnav", "2-workers", 0),
        ("inspection", "2-workers", 8),  # the egocentric memory: per-env state, a Dict key
    ],
)
def test_batched_vec_envs_match_dummy_vec_env_bit_for_bit(task, kind, memory_cells):
    n, steps = 5, 40
    dummy = DummyVecEnv(_factories(task, n, memory_cells))
    batched = _vec_env(kind, _factories(task, n, memory_cells))
    try:
        for venv in (dummy, batched):
            venv.seed(7)
        first = dummy.reset()
        _same(first, batched.reset(), "reset")
        _same(dummy.reset_infos, batched.reset_infos, "reset_infos")
        rng = np.random.default_rng(0)
        resets = 0
        for step in range(steps):
            actions = rng.uniform([0, 0, -1], [1, 1, 1], size=(n, 3)).astype(np.float32)
            actions[rng.random(n) < 0.6, 0] = 0.0
            out_d, out_b = dummy.step(actions), batched.step(actions)
            for name, a, b in zip(("obs", "rewards", "dones", "infos"), out_d, out_b, strict=True):
                _same(a, b, f"step {step} {name}")
            _same(dummy.reset_infos, batched.reset_infos, f"step {step} reset_infos")
            resets += int(out_d[2].sum())
        assert resets >= n  # episodes ended (max_steps 12) and were replaced mid-run
        # the same seed again: the same first observations, bit for bit
        batched.seed(7)
        _same(first, batched.reset(), "reset after seed(7) again")
    finally:
        batched.close()


def test_sos_vec_env_refuses_wrapped_envs():
    import gymnasium as gym

    import sos_bench.learn.envs  # noqa: F401

    with pytest.raises(TypeError, match="SosEnv"):
        SosVecEnv([lambda: gym.make("sos/Inspection-v1", episodes=TEST_SPLIT)])
