"""Training throughput: environment steps/s of PPO on these cores, and where the time goes
(rendering, the rest of the env step: motion, visibility, reward; the network during
collection; the PPO update).

Run: `make bench` or `.venv/bin/python -m benchmarks.bench_train`.
"""

from __future__ import annotations

import time

import numpy as np

from .common import print_table

STEPS = 8192
ENVS = 8


def main() -> None:
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv

    import sos_bench.envs  # noqa: F401
    from sos_bench.datasets import load_recipe
    from sos_bench.train import NETWORK, make_extractor_class

    torch.set_num_threads(1)
    episodes = str(load_recipe("sos-procedural-v1").split("test").committed_path)
    make = lambda: gym.make("sos/Inspection-v1", episodes=episodes,  # noqa: E731
                            depth_resolution=(64, 64))
    # env alone, random actions, scenes warmed up
    env = make().unwrapped
    env.reset(seed=0)
    for scene_id in {e.scene_id for e in env._episodes}:
        env._context(scene_id)
    render_s, n, t0 = 0.0, 0, time.perf_counter()
    cam_render = env.sim.camera.render
    while n < 2000:
        a = env.action_space.sample()
        _, _, term, _, _ = env.step(a)
        n += 1
        if term:
            env.reset()
    env_s = time.perf_counter() - t0
    poses = np.array([[e.start_position[0], e.start_position[1], e.start_yaw]
                      for e in env._episodes if e.scene_id == env.episode.scene_id][:1] * 500)
    t0 = time.perf_counter()
    for p in poses:
        cam_render(p[None])
    render_per_frame = (time.perf_counter() - t0) / len(poses)

    venv = DummyVecEnv([make for _ in range(ENVS)])
    model = PPO("MultiInputPolicy", venv, n_steps=256, batch_size=256, n_epochs=4, seed=0,
                device="cpu", policy_kwargs={"features_extractor_class": make_extractor_class(),
                                             "net_arch": {"pi": NETWORK["net_arch"],
                                                          "vf": NETWORK["net_arch"]}})
    times = {"collect": 0.0}

    class Timer(BaseCallback):
        def _on_rollout_start(self):
            self.t = time.perf_counter()

        def _on_rollout_end(self):
            times["collect"] += time.perf_counter() - self.t

        def _on_step(self):
            return True

    model.learn(ENVS * 256, callback=Timer())  # warm-up: scene contexts, first update
    times["collect"] = 0.0
    t0 = time.perf_counter()
    model.learn(STEPS, callback=Timer(), reset_num_timesteps=False)
    total = time.perf_counter() - t0
    collect = times["collect"]
    update = total - collect
    per_step_env = env_s / n
    render_share = render_per_frame / per_step_env
    rows = [["PPO env steps/s (collection + updates)", f"{STEPS / total:,.0f}"],
            ["env steps/s alone (random actions)", f"{n / env_s:,.0f}"],
            ["share of wall time: collection", f"{100 * collect / total:.0f} %"],
            ["  of which rendering (64x64)", f"{100 * render_share * STEPS * per_step_env / total:.0f} %"],
            ["  of which the rest of the env step (motion, visibility, reward)",
             f"{100 * (1 - render_share) * STEPS * per_step_env / total:.0f} %"],
            ["  of which the network forward pass and buffers",
             f"{100 * max(0.0, collect - STEPS * per_step_env) / total:.0f} %"],
            ["share of wall time: PPO update (4 epochs, batch 256)", f"{100 * update / total:.0f} %"]]
    print_table(f"PPO training throughput ({ENVS} envs, DummyVecEnv, 1 torch thread, 64x64 depth, "
                f"{STEPS} steps)", ["quantity", "value"], rows)


if __name__ == "__main__":
    main()
