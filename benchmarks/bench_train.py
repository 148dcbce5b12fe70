"""Training throughput: environment steps/s of PPO on these cores, where the time goes
(rendering, the reward, the rest of the env step, the network during collection, the PPO update),
and how the settings that use the second core change it.

Run: `make bench` or `.venv/bin/python -m benchmarks.bench_train`.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from sos_bench.datasets import load_recipe
from sos_bench.learn import rewards

from .common import print_table

if TYPE_CHECKING:  # gymnasium is optional (the learn extra): imported where it is used
    import gymnasium as gym

    from sos_bench.learn.envs import SosEnv

STEPS = 8192
ENVS = 8
N_STEPS = 256
CONFIGS = [  # (vector env, torch threads, PPO epochs); the first is the shipped runs' setting
    ("DummyVecEnv", 1, 4),
    ("SosVecEnv", 1, 4),
    ("DummyVecEnv", 2, 4),
    ("SosVecEnv", 2, 4),
    ("SubprocVecEnv", 2, 4),
    ("SubprocVecEnv", 2, 2),
]


def _episodes() -> str:
    return str(load_recipe("sos-procedural-v1").split("test").committed_path)


def _make_env() -> gym.Env:
    import gymnasium as gym

    import sos_bench.learn.envs  # noqa: F401

    return gym.make(
        "sos_bench.learn.envs:sos/Inspection-v1", episodes=_episodes(), depth_resolution=(64, 64)
    )


def env_breakdown() -> dict:
    """Seconds per env step (random actions, scenes warmed up): total, rendering, reward."""
    # gymnasium, imported by envs, is an optional dependency (the learn extra)
    from sos_bench.learn import envs as envs_module

    env = cast("SosEnv", _make_env().unwrapped)
    env.reset(seed=0)
    env.preload_scenes()
    spent = {"reward": 0.0}
    original = rewards.inspection_reward_terms

    def timed_reward(*args: Any, **kwargs: Any) -> dict:
        t = time.perf_counter()
        out = original(*args, **kwargs)
        spent["reward"] += time.perf_counter() - t
        return out

    envs_module.rewards.inspection_reward_terms = timed_reward
    try:
        n, t0 = 0, time.perf_counter()
        while n < 2000:
            _, _, term, _, _ = env.step(env.action_space.sample())
            n += 1
            if term:
                env.reset()
        total = time.perf_counter() - t0
    finally:
        envs_module.rewards.inspection_reward_terms = original
    episode, sim = env.episode, env.sim
    if episode is None or sim is None:
        raise RuntimeError("the environment has no episode after reset()")
    poses = np.array(
        [
            [e.start_position[0], e.start_position[1], e.start_yaw]
            for e in env._episodes
            if e.scene_id == episode.scene_id
        ][:1]
        * 500
    )
    render = sim.camera.render
    t0 = time.perf_counter()
    for p in poses:
        render(p[None])
    render_s = (time.perf_counter() - t0) / len(poses)
    return {"step": total / n, "render": render_s, "reward": spent["reward"] / n}


def ppo_rate(vec_env: str, threads: int, epochs: int) -> dict:
    """PPO env steps/s (collection + updates) and the collection share, after a warm-up."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from sos_bench.learn.train import ppo_policy_kwargs
    from sos_bench.learn.vecenv import SosVecEnv

    torch.set_num_threads(threads)

    cls = {"DummyVecEnv": DummyVecEnv, "SubprocVecEnv": SubprocVecEnv, "SosVecEnv": SosVecEnv}
    make = (lambda: _make_env().unwrapped) if vec_env == "SosVecEnv" else _make_env
    venv = cls[vec_env]([make for _ in range(ENVS)])
    model = PPO(
        "MultiInputPolicy",
        venv,
        n_steps=N_STEPS,
        batch_size=256,
        n_epochs=epochs,
        seed=0,
        device="cpu",
        policy_kwargs=ppo_policy_kwargs(),
    )
    times = {"collect": 0.0}

    class Timer(BaseCallback):
        def _on_rollout_start(self) -> None:
            self.t = time.perf_counter()

        def _on_rollout_end(self) -> None:
            times["collect"] += time.perf_counter() - self.t

        def _on_step(self) -> bool:
            return True

    try:
        venv.env_method("preload_scenes")  # every scene built in every env's process
        model.learn(ENVS * N_STEPS, callback=Timer())  # warm-up: the first update
        times["collect"] = 0.0
        t0 = time.perf_counter()
        model.learn(STEPS, callback=Timer(), reset_num_timesteps=False)
        total = time.perf_counter() - t0
    finally:
        venv.close()
    return {"rate": STEPS / total, "total": total, "collect": times["collect"]}


def main() -> None:
    env = env_breakdown()
    runs = [(cfg, ppo_rate(*cfg)) for cfg in CONFIGS]
    base = runs[0][1]
    env_total = STEPS * env["step"]
    share = lambda s: f"{100 * s / base['total']:.0f} %"  # noqa: E731
    rows: list[list] = [
        ["PPO env steps/s (collection + updates)", f"{base['rate']:,.0f}"],
        ["env steps/s alone (random actions)", f"{1 / env['step']:,.0f}"],
        ["share of wall time: collection", share(base["collect"])],
        ["  of which rendering (64x64)", share(STEPS * env["render"])],
        ["  of which the reward", share(STEPS * env["reward"])],
        [
            "  of which the rest of the env step (motion, collision, visibility)",
            share(env_total - STEPS * (env["render"] + env["reward"])),
        ],
        [
            "  of which the network forward pass and buffers",
            share(max(0.0, base["collect"] - env_total)),
        ],
        [
            "share of wall time: PPO update (4 epochs, batch 256)",
            share(base["total"] - base["collect"]),
        ],
    ]
    print_table(
        f"PPO training throughput, where the time goes ({ENVS} envs, DummyVecEnv, "
        f"1 torch thread, 64x64 depth, {STEPS} steps)",
        ["quantity", "value"],
        rows,
    )
    rows = [
        [
            vec,
            threads,
            epochs,
            f"{r['rate']:,.0f}",
            f"{r['rate'] / base['rate']:.2f}",
            f"{100 * r['collect'] / r['total']:.0f} %",
        ]
        for (vec, threads, epochs), r in runs
    ]
    print_table(
        f"PPO env steps/s by setting (same run, {ENVS} envs, 64x64, {STEPS} steps each)",
        ["vector env", "torch threads", "epochs", "steps/s", "vs first row", "collection share"],
        rows,
    )


if __name__ == "__main__":
    main()
