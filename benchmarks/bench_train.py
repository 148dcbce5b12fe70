"""Training throughput: environment steps/s of PPO on these cores against the same envs alone
(random actions), for the paper's network and the memory network, with SB3's stock update, with
FastPPO's (sos_bench.learn.fast_ppo) and with APPO (sos_bench.learn.appo: the update one rollout
behind, beside collection; the envs in this process, and in one worker process,
SosProcessVecEnv); and where the stock run's time goes (rendering, the reward, the rest of the
env step, the network during collection, the PPO update). For APPO: the learner's busy share
of the wall time and the share the envs waited for it.

Every measurement is repeated REPEATS times, interleaved (env alone, stock, fast, appo, env
alone, ...), and the median taken, so that the ratios hold on a shared machine. CPU time counts
every thread of this process and the worker's. About 6-7 min on 2 idle cores.

Run: `make bench` or `.venv/bin/python -m benchmarks.bench_train`.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from sos_bench.datasets import load_recipe
from sos_bench.learn import rewards

from .common import print_table

if TYPE_CHECKING:  # gymnasium is optional (the learn extra): imported where it is used
    import gymnasium as gym

    from sos_bench.learn.envs import SosEnv

STEPS = 4096
ENVS = 8
N_STEPS = 256
REPEATS = 2
NETWORKS = [  # (name, memory cells, memory channels): the paper's and the shipped sos's
    ("paper (no memory)", 0, 0),
    ("memory [3, 24, 24]", 24, 3),
]
LEARNERS = [  # (name, PPO class, torch threads of the update); the first is SB3's stock update
    ("SB3 PPO, 1 thread", "stock", 1),
    ("FastPPO, update on 2 threads", "fast", 2),
    ("APPO, envs in this process", "appo", 1),
    ("APPO, envs in 1 worker process", "appo-worker", 1),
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


def _make_vec_env(memory_cells: int, memory_channels: int, workers: int = 0) -> Any:
    """SosVecEnv over ENVS SosEnv of the committed test split, every scene built (``workers``
    > 0: SosProcessVecEnv over that many worker processes)."""
    from sos_bench.learn.envs import SosEnv
    from sos_bench.learn.vecenv import SosProcessVecEnv, SosVecEnv

    options: dict[str, Any] = {"episodes": _episodes(), "depth_resolution": (64, 64)}
    if memory_cells:
        options.update(memory_cells=memory_cells, memory_channels=memory_channels)

    def make(i: int) -> Any:
        def thunk() -> SosEnv:
            env = SosEnv(**options)
            env.reset(seed=i)
            return env

        return thunk

    fns = [make(i) for i in range(ENVS)]
    venv = SosProcessVecEnv(fns, workers) if workers else SosVecEnv(fns)
    venv.seed(0)
    venv.env_method("preload_scenes")
    return venv


def env_rate(venv: Any) -> float:
    """The vector env's steps/s with random actions (seeded), after a rollout's warm-up."""
    rng = np.random.default_rng(0)
    low, high = venv.action_space.low, venv.action_space.high
    venv.reset()
    for _ in range(N_STEPS // 4):
        venv.step(rng.uniform(low, high, (ENVS, len(low))).astype(np.float32))
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(STEPS // ENVS):
        venv.step(rng.uniform(low, high, (ENVS, len(low))).astype(np.float32))
    return {
        "rate": STEPS / (time.perf_counter() - t0),
        "cpu": (time.process_time() - c0) / STEPS,
    }


def _worker_cpu_s(venv: Any) -> float:
    """CPU seconds of the vector env's worker processes (0 for an env in this process)."""
    total = 0.0
    for process in getattr(venv, "processes", []):
        fields = Path(f"/proc/{process.pid}/stat").read_text().rsplit(")", 1)[1].split()
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


def _cpu_s(venv: Any) -> float:
    """CPU seconds of this process (every thread) and of the vector env's worker processes."""
    return time.process_time() + _worker_cpu_s(venv)


def _overlap(spans: list[tuple[float, float]], t0: float, t1: float) -> float:
    """Seconds of the (start, end) spans within [t0, t1]."""
    return sum(max(0.0, min(b, t1) - max(a, t0)) for a, b in spans)


def ppo_rate(venv: Any, learner: str, update_threads: int) -> dict:
    """PPO env steps/s (collection + updates) and the collection's seconds, in the steady
    state: from the start of rollout 1 (rollout 0 and, for PPO, its update are the warm-up) to
    the start of rollout 1 + STEPS / (ENVS * N_STEPS), where the run stops; so every learner
    is timed over the same rollouts and as many updates (APPO's update k runs beside rollout
    k + 1, and it is not timed filling or draining its pipeline). Collection on one torch
    thread. APPO: also the learner's busy seconds and the seconds the envs waited for it."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from sos_bench.learn.appo import APPO
    from sos_bench.learn.fast_ppo import FastPPO
    from sos_bench.learn.train import ppo_policy_kwargs

    torch.set_num_threads(1)
    settings: dict[str, Any] = {
        "n_steps": N_STEPS,
        "batch_size": 256,
        "n_epochs": 4,
        "seed": 0,
        "device": "cpu",
        "policy_kwargs": ppo_policy_kwargs(),
    }
    spans: dict[str, list[tuple[float, float]]] = {"collect": [], "busy": [], "wait": []}
    update_cpu: list[float] = []  # the learner thread's CPU seconds per update
    collect_cpu = {"main": 0.0, "worker": 0.0}  # over the timed rollouts
    if learner == "fast":
        model: PPO = FastPPO("MultiInputPolicy", venv, update_threads=update_threads, **settings)
    elif learner.startswith("appo"):

        class TimedAPPO(APPO):
            def _update(self, *args: Any) -> dict[str, Any]:
                t, c = time.perf_counter(), time.thread_time()
                try:
                    return super()._update(*args)
                finally:
                    spans["busy"].append((t, time.perf_counter()))
                    update_cpu.append(time.thread_time() - c)

            def wait_for_update(self) -> None:
                t = time.perf_counter()
                try:
                    super().wait_for_update()
                finally:
                    spans["wait"].append((t, time.perf_counter()))

        model = TimedAPPO("MultiInputPolicy", venv, **settings)
    else:
        torch.set_num_threads(update_threads)
        model = PPO("MultiInputPolicy", venv, **settings)
    rollouts = STEPS // (ENVS * N_STEPS)
    marks: list[tuple[float, float]] = []  # (wall, CPU) at the start of rollouts 1 to the last

    class Timer(BaseCallback):
        def _on_rollout_start(self) -> None:
            self.t = time.perf_counter()
            self.c, self.w = time.thread_time(), _worker_cpu_s(venv)
            if 1 <= self.rollout <= 1 + rollouts:
                marks.append((self.t, _cpu_s(venv)))
            self.rollout += 1

        def _on_rollout_end(self) -> None:
            spans["collect"].append((self.t, time.perf_counter()))
            if 2 <= self.rollout <= 1 + rollouts:  # (counted at the start: rollouts 1 on)
                collect_cpu["main"] += time.thread_time() - self.c
                collect_cpu["worker"] += _worker_cpu_s(venv) - self.w

        def _on_step(self) -> bool:
            return self.rollout <= 1 + rollouts  # stop at the first step of the last

    timer = Timer()
    timer.rollout = 0
    try:
        model.learn((rollouts + 2) * ENVS * N_STEPS, callback=timer)
    finally:
        torch.set_num_threads(1)
    (t0, c0), (t1, c1) = marks[0], marks[-1]
    total = t1 - t0
    return {
        "rate": STEPS / total,
        "total": total,
        "collect": _overlap(spans["collect"], t0, t1),
        "cpu": (c1 - c0) / STEPS,
        "busy": _overlap(spans["busy"], t0, t1) / total,
        "wait": _overlap(spans["wait"], t0, t1) / total,
        # APPO's timed updates are updates 0 to rollouts - 1 (beside rollouts 1 to rollouts)
        "learner_cpu": sum(update_cpu[:rollouts]) / STEPS,
        "collect_cpu": collect_cpu["main"] / STEPS,
        "worker_cpu": collect_cpu["worker"] / STEPS,
    }


def appo_model_step(r: list[dict]) -> float:
    """Seconds per env step that APPO's CPU figures give on 2 idle cores: collection (this
    process's main thread, then the worker's step, in turn) beside the learner, so the larger
    of the two, and at least their sum over 2 cores (GIL waits not counted)."""
    collect = _median(r, "collect_cpu") + _median(r, "worker_cpu")
    learner = _median(r, "learner_cpu")
    return max(collect, learner, (collect + learner) / 2)


def measure() -> dict[tuple[str, str], list[dict]]:
    """(network, "env" or a learner) -> the REPEATS measurements, interleaved."""
    runs: dict[tuple[str, str], list[dict]] = {}
    for name, cells, channels in NETWORKS:
        venv = _make_vec_env(cells, channels)
        worker = _make_vec_env(cells, channels, workers=1)
        try:
            for _ in range(REPEATS):
                runs.setdefault((name, "env"), []).append(env_rate(venv))
                for learner, kind, threads in LEARNERS:
                    env = worker if kind == "appo-worker" else venv
                    runs.setdefault((name, learner), []).append(ppo_rate(env, kind, threads))
                    print(f"measured {name}, {learner}", file=sys.stderr, flush=True)
        finally:
            venv.close()
            worker.close()
    return runs


def _median(runs: list[dict], key: str = "rate") -> float:
    return float(np.median([r[key] for r in runs]))


def main() -> None:
    env = env_breakdown()
    runs = measure()
    paper = NETWORKS[0][0]
    stock = runs[(paper, LEARNERS[0][0])]
    base = {k: _median(stock, k) for k in ("rate", "total", "collect")}
    steps = STEPS
    env_total = steps * env["step"]
    share = lambda s: f"{100 * s / base['total']:.0f} %"  # noqa: E731
    rows: list[list] = [
        ["PPO env steps/s (collection + updates)", f"{base['rate']:,.0f}"],
        ["env steps/s alone (one env, random actions)", f"{1 / env['step']:,.0f}"],
        ["share of wall time: collection", share(base["collect"])],
        ["  of which rendering (64x64)", share(steps * env["render"])],
        ["  of which the reward", share(steps * env["reward"])],
        [
            "  of which the rest of the env step (motion, collision, visibility)",
            share(env_total - steps * (env["render"] + env["reward"])),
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
        f"SB3's PPO, where the time goes ({ENVS} envs, SosVecEnv, 1 torch thread, 64x64 depth, "
        f"the paper's network, {STEPS} steps, median of {REPEATS})",
        ["quantity", "value"],
        rows,
    )
    rows = []
    for name, _, _ in NETWORKS:
        alone, alone_cpu = _median(runs[(name, "env")]), _median(runs[(name, "env")], "cpu")
        rows.append(
            [
                name,
                "the envs alone (random actions)",
                f"{alone:,.0f}",
                "1.00",
                "",
                f"{1e3 * alone_cpu:.2f}",
                "1.00",
                "",
            ]
        )
        for learner, kind, _ in LEARNERS:
            r = runs[(name, learner)]
            rate, cpu = _median(r), _median(r, "cpu")
            update = 1 - _median(r, "collect") / _median(r, "total")
            appo = kind.startswith("appo")
            overlap = (
                f"{100 * _median(r, 'busy'):.0f} % / {100 * _median(r, 'wait'):.0f} %; CPU "
                f"{1e3 * _median(r, 'collect_cpu'):.2f} + {1e3 * _median(r, 'worker_cpu'):.2f}"
                f" / {1e3 * _median(r, 'learner_cpu'):.2f} ms; model "
                f"{alone_cpu / appo_model_step(r):.2f}"
                if appo
                else ""
            )
            rows.append(
                [
                    name,
                    learner,
                    f"{rate:,.0f}",
                    f"{rate / alone:.2f}",
                    "" if appo else f"{100 * update:.0f} %",
                    f"{1e3 * cpu:.2f}",
                    f"{alone_cpu / cpu:.2f}",
                    overlap,
                ]
            )
    print_table(
        f"PPO env steps/s against the envs alone (same run, {ENVS} envs in SosVecEnv, 64x64, "
        f"{STEPS} steps each after a warm-up, median of {REPEATS} interleaved; goal: PPO/env "
        ">= 0.7)",
        [
            "network",
            "what steps",
            "steps/s",
            "PPO / env alone",
            "update share",
            "CPU ms per step (all threads)",
            "env CPU / PPO CPU",
            "APPO: learner busy / envs waiting (share of wall); CPU per step: collection "
            "(main + worker) / learner; the model's PPO/env on 2 idle cores",
        ],
        rows,
    )


if __name__ == "__main__":
    main()
