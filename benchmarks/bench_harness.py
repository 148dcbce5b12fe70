"""Harness speed: steps/s of the `random` policy through EpisodeSim (render, motion, collision
test, visibility, observation) vs render-only frames/s on the same poses, one frame per call.

Run: `make bench` or `.venv/bin/python -m benchmarks.bench_harness`.
"""

from __future__ import annotations

import time

import numpy as np

from sos_bench.context import SceneContext
from sos_bench.datasets import load_recipe
from sos_bench.episodes import read_episodes
from sos_bench.episodes.resolve import load_episode_scene
from sos_bench.modes import Mode
from sos_bench.policies import load_policy
from sos_bench.sim import EpisodeSim

from .common import print_table

EPISODES = 12


def main() -> None:
    split = load_recipe("sos-procedural-v1").split("test")
    episodes, meta = read_episodes(split.committed_path)
    scene_id = episodes[0].scene_id
    eps = [e for e in episodes if e.scene_id == scene_id][:EPISODES]
    context = SceneContext.from_scene(load_episode_scene(meta, scene_id), meta.spec)
    loaded = load_policy("random")
    rows = []
    for mode in Mode.values():
        trajectories, steps, t_harness = [], 0, 0.0
        for k, ep in enumerate(eps):
            sim = EpisodeSim(context, ep, mode)
            loaded.policy.reset(seed=k)
            t0 = time.perf_counter()
            obs = sim.reset()
            done = sim.outcome is not None
            while not done:
                obs, done, _ = sim.step(loaded.policy.act(obs))
            t_harness += time.perf_counter() - t0
            steps += sim.steps + 1  # reset renders a frame too
            trajectories.append(sim.trajectory)
        poses = np.concatenate(trajectories)
        cam = context.camera(128, 128)
        t0 = time.perf_counter()
        for pose in poses:
            cam.render(pose[None])
        t_render = time.perf_counter() - t0
        harness, render = steps / t_harness, len(poses) / t_render
        rows.append([mode, f"{harness:,.0f}", f"{render:,.0f}", f"{harness / render:.2f}"])
    print_table(
        f"Harness vs render-only on {scene_id} ({EPISODES} episodes of `random`, "
        "128x128, one process)",
        ["mode", "harness steps/s", "render-only frames/s (same poses)", "ratio (goal >= 0.8)"],
        rows,
    )


if __name__ == "__main__":
    main()
