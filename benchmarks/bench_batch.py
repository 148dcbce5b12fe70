"""Batched stepping: env steps/s of ``step_many`` against one ``EpisodeSim.step`` at a time on
the same episodes and actions (random actions, 64 x 64 depth, mode ncns), and evaluate
episodes/s of the shipped ``sos`` policy with ``act_batch`` against the same policy called per
episode (``--policy-arg batch_size=1``), same rows checked. Each ratio is measured in one run.

Run: `make bench` or `.venv/bin/python -m benchmarks.bench_batch`.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from sos_bench.batchsim import reset_many, step_many
from sos_bench.context import SceneContext
from sos_bench.datasets import load_recipe
from sos_bench.episodes import read_episodes
from sos_bench.episodes.resolve import load_episode_scene
from sos_bench.episodes.schema import Episode
from sos_bench.evaluate import EvaluationRequest, evaluate
from sos_bench.sim import EpisodeSim

from .common import print_table

STEPS = 30
EVAL_EPISODES_PER_SCENE = 3


def _random_actions(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform([0.0, 0.0, -1.0], [1.0, 1.0, 1.0], size=(STEPS, n, 3))


def _env_rates(context: SceneContext, episodes: list[Episode], n: int) -> tuple[float, float]:
    eps = [episodes[k % len(episodes)] for k in range(n)]
    actions = _random_actions(n, n)

    def sims() -> list[EpisodeSim]:
        return [
            EpisodeSim(context, ep, "cs", depth_resolution=(64, 64), max_steps=10**6) for ep in eps
        ]

    single = sims()
    t0 = time.perf_counter()
    for sim in single:
        sim.reset()
    for step in range(STEPS):
        for sim, action in zip(single, actions[step], strict=True):
            sim.step(action)
    t_single = time.perf_counter() - t0
    batch = sims()
    t0 = time.perf_counter()
    reset_many(batch)
    for step in range(STEPS):
        step_many(batch, actions[step])
    t_batch = time.perf_counter() - t0
    for a, b in zip(single, batch, strict=True):
        assert a.trajectory.tobytes() == b.trajectory.tobytes()
    steps = n * (STEPS + 1)
    return steps / t_single, steps / t_batch


def _eval_rate(batch_size: int, out: Path) -> tuple[float, float, list]:
    """(episodes per wall second, episodes per CPU second of this process, the rows); CPU
    time because the machine may be shared (--workers 1 runs everything in this process)."""
    request = EvaluationRequest(
        policy="sos",
        policy_args={"batch_size": batch_size},
        episodes=load_recipe("sos-procedural-v1").split("test").committed_path,
        modes=("cs", "cns", "ncns"),
        max_episodes_per_scene=EVAL_EPISODES_PER_SCENE,
    )
    t0, c0 = time.perf_counter(), time.process_time()
    results = evaluate(request, out, workers=1, progress=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n = len(results["episodes"])
    return n / wall, n / cpu, results["episodes"]


def main() -> None:
    split = load_recipe("sos-procedural-v1").split("test")
    episodes, meta = read_episodes(split.committed_path)
    scene_id = episodes[0].scene_id
    eps = [e for e in episodes if e.scene_id == scene_id]
    context = SceneContext.from_scene(load_episode_scene(meta, scene_id), meta.spec)
    rows = []
    for n in (8, 32):
        single, batched = _env_rates(context, eps, n)
        rows.append([n, f"{single:,.0f}", f"{batched:,.0f}", f"{batched / single:.2f}"])
    print_table(
        f"Batched vs per-episode env steps on {scene_id} (random actions, cs, 64x64, one process)",
        ["episodes", "per-episode steps/s", "step_many steps/s", "ratio"],
        rows,
    )

    with tempfile.TemporaryDirectory() as tmp:
        _eval_rate(1, Path(tmp) / "warm.json")  # grids into the cache, torch imported
        single, single_cpu, rows_single = _eval_rate(1, Path(tmp) / "single.json")
        batched, batched_cpu, rows_batched = _eval_rate(32, Path(tmp) / "batched.json")
    same = "yes" if rows_single == rows_batched else "NO"
    print_table(
        f"evaluate --policy sos, {EVAL_EPISODES_PER_SCENE} test episodes per scene x 3 "
        "modes, --workers 1 (grids cached)",
        ["", "per episode (batch_size=1)", "act_batch (32)", "ratio", "same rows"],
        [
            [
                "episodes / wall s",
                f"{single:.2f}",
                f"{batched:.2f}",
                f"{batched / single:.2f}",
                same,
            ],
            [
                "episodes / CPU s",
                f"{single_cpu:.2f}",
                f"{batched_cpu:.2f}",
                f"{batched_cpu / single_cpu:.2f}",
                same,
            ],
        ],
    )


if __name__ == "__main__":
    main()
