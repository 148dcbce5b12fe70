"""Vector-env throughput on these cores: env steps/s with random actions of the in-process
SosVecEnv (every env in one batched simulator call) against SosProcessVecEnv with 1 and 2
worker processes (each stepping its share in one batched call, buffers in shared memory),
the speed-ups, the start-up cost and the per-step synchronisation cost.

All the vector envs of one env count are alive at once and measured in turn, several times
(interleaved; the median), so that the ratios come from one run under one load.

Run: `.venv/bin/python -m benchmarks.bench_vecenv` (about 1-2 minutes on an idle machine).
"""

from __future__ import annotations

import os
import statistics
import time
from typing import Any

import numpy as np

from sos_bench.datasets import load_recipe

from .common import print_table

ENV_COUNTS = (8, 16)
WORKERS = (1, 2)
DEPTH = (64, 64)
STEPS = 150
"""Vector steps per measurement (STEPS x envs env steps)."""
REPEATS = 5
WARMUP = 20
SYNC_CALLS = 200


def _episodes() -> str:
    return str(load_recipe("sos-procedural-v1").split("test").committed_path)


def _make_env() -> Any:
    from sos_bench.learn.envs import SosEnv

    return SosEnv(_episodes(), task="inspection", depth_resolution=DEPTH)


def _actions(n: int, steps: int, seed: int) -> np.ndarray:
    """float32 [steps, n, 3], uniform over the action box (half of them turns)."""
    rng = np.random.default_rng(seed)
    low, high = np.array([0.0, 0.0, -1.0]), np.ones(3)
    return rng.uniform(low, high, size=(steps, n, 3)).astype(np.float32)


def _build(kind: str, n: int, start_method: str | None = None) -> tuple[Any, float]:
    """(vector env seeded and reset with every scene built in every process, seconds)."""
    from sos_bench.learn.vecenv import SosProcessVecEnv, SosVecEnv

    t0 = time.perf_counter()
    venv: Any
    if kind == "in-process":
        venv = SosVecEnv([_make_env] * n)
    else:
        venv = SosProcessVecEnv([_make_env] * n, workers=int(kind), start_method=start_method)
    venv.env_method("preload_scenes")
    venv.seed(0)
    venv.reset()
    return venv, time.perf_counter() - t0


def _worker_cpu(venv: Any) -> float:
    """CPU seconds (user + system) the workers of ``venv`` have used (Linux /proc; 0.0 for
    the in-process env, nan where there is no /proc)."""
    total = 0.0
    for process in getattr(venv, "processes", []):
        try:
            with open(f"/proc/{process.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            return float("nan")
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


def _rate(venv: Any, actions: np.ndarray) -> dict[str, float]:
    """Env steps/s (``rate``), main-process and workers' CPU s per env step (``main_cpu``,
    ``worker_cpu``) and, for worker processes, from each step's ``last_step_times``: a
    worker's mean wait for the slowest share (``wait``, s per env step), the rest of the round
    trip beyond the slowest share (``trip``: the command's and replies' way, s per env step)
    and the slowest share's CPU over the shares' mean (``imbalance``)."""
    n = actions.size // 3
    waits, trips, slowest, mean = 0.0, 0.0, 0.0, 0.0
    t0, c0, w0 = time.perf_counter(), time.process_time(), _worker_cpu(venv)
    for a in actions:
        venv.step(a)
        times = getattr(venv, "last_step_times", None)
        if times is not None:
            ends = [ended - began for began, ended, _ in times.workers]
            last = max(ended for _, ended, _ in times.workers)
            waits += sum(last - ended for _, ended, _ in times.workers) / len(ends)
            trips += (times.received - times.sent) - max(ends)
            cpus = [cpu for _, _, cpu in times.workers]
            slowest, mean = slowest + max(cpus), mean + sum(cpus) / len(cpus)
    wall, cpu, workers = (
        time.perf_counter() - t0,
        time.process_time() - c0,
        _worker_cpu(venv) - w0,
    )
    return {
        "rate": n / wall,
        "main_cpu": cpu / n,
        "worker_cpu": workers / n,
        "wait": waits / n,
        "trip": trips / n,
        "imbalance": slowest / mean if mean else 1.0,
    }


def _threads(venv: Any) -> tuple[int, float]:
    """(threads of the workers, CPU seconds their threads other than the main one used), from
    Linux /proc ((0, 0.0) in-process or without /proc): a thread pool that works shows."""
    count, others = 0, 0.0
    for process in getattr(venv, "processes", []):
        try:
            tasks = os.listdir(f"/proc/{process.pid}/task")
            for tid in tasks:
                with open(f"/proc/{process.pid}/task/{tid}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
                count += 1
                if int(tid) != process.pid:
                    others += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except OSError:
            return 0, 0.0
    return count, others


def _sync_us(venv: Any) -> float:
    """Median microseconds of a round trip to every env's process that does nothing."""
    times = []
    for _ in range(SYNC_CALLS):
        t0 = time.perf_counter()
        venv.get_attr("max_steps")
        times.append(time.perf_counter() - t0)
    return 1e6 * statistics.median(times)


def measure(n: int) -> dict[str, dict[str, float]]:
    """Per kind (in-process, 1, 2 workers): the medians of ``_rate``'s figures, start-up s,
    sync us, the workers' threads."""
    kinds = ["in-process", *(str(w) for w in WORKERS)]
    built = {kind: _build(kind, n) for kind in kinds}
    rates: dict[str, list[dict[str, float]]] = {kind: [] for kind in kinds}
    try:
        for kind in kinds:
            _rate(built[kind][0], _actions(n, WARMUP, seed=1))  # (episodes under way)
        before = {kind: _threads(built[kind][0]) for kind in kinds}
        for rep in range(REPEATS):
            actions = _actions(n, STEPS, seed=100 + rep)
            for kind in kinds if rep % 2 == 0 else kinds[::-1]:
                rates[kind].append(_rate(built[kind][0], actions))
        sync = {kind: _sync_us(built[kind][0]) for kind in kinds}
        threads = {kind: _threads(built[kind][0]) for kind in kinds}  # (after - before)
        threads = {k: (count, cpu - before[k][1]) for k, (count, cpu) in threads.items()}
    finally:
        for venv, _ in built.values():
            venv.close()
    return {
        kind: {
            **{
                name: statistics.median(r[name] for r in rates[kind])
                for name in ("rate", "main_cpu", "worker_cpu", "wait", "trip", "imbalance")
            },
            "startup": built[kind][1],
            "constructor": float(getattr(built[kind][0], "startup_s", float("nan"))),
            "sync": sync[kind],
            "threads": threads[kind][0],
            "thread_cpu": threads[kind][1],
        }
        for kind in kinds
    }


def _burn(kind: str) -> float:
    """CPU seconds of a fixed piece of work: ``compute`` (Python arithmetic, in the caches)
    or ``memory`` (numpy gathers from 64 MB, beyond the 16 MB L3)."""
    t0 = time.process_time()
    if kind == "compute":
        x = 0
        for i in range(2_000_000):
            x += i * i % 7
    else:
        rng = np.random.default_rng(0)
        big = np.arange(8 << 20, dtype=np.float64)
        index = rng.integers(0, big.size, size=1 << 20)
        for _ in range(20):
            big[index].sum()
    return time.process_time() - t0


def contention() -> dict[str, float]:
    """Per kind of work: its CPU per piece in 2 processes at once over 1 process alone, the
    control for the workers' rise in CPU per env step with 2 workers (what the 2 cores do to
    each other, whatever the code: shared caches, memory, the host's cores)."""
    import multiprocessing as mp

    out = {}
    with mp.get_context("spawn").Pool(2) as pool:
        pool.map(_burn, ["compute", "compute"])  # (started, imported)
        for kind in ("compute", "memory"):
            alone, together = [], []
            for _ in range(3):
                alone.append(pool.apply(_burn, (kind,)))
                together.extend(pool.map(_burn, [kind, kind], chunksize=1))
            out[kind] = statistics.median(together) / statistics.median(alone)
    return out


def startup_by_method(n: int = 8, workers: int = 2) -> dict[str, float]:
    """Seconds to a reset vector env of ``workers`` processes, by start method."""
    out = {}
    for method in ("forkserver", "spawn"):
        venv, seconds = _build(str(workers), n, start_method=method)
        venv.close()
        out[method] = seconds
    return out


def main() -> None:
    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    results = {n: measure(n) for n in ENV_COUNTS}
    methods = startup_by_method()
    control = contention()
    rows: list[list] = []
    for n, by_kind in results.items():
        base, one = by_kind["in-process"]["rate"], by_kind["1"]["rate"]
        for kind, r in by_kind.items():
            label = "SosVecEnv (in-process)" if kind == "in-process" else f"{kind} worker(s)"
            rows.append(
                [
                    n,
                    label,
                    f"{r['rate']:,.0f}",
                    f"{r['rate'] / base:.2f}",
                    "-" if kind == "in-process" else f"{r['rate'] / one:.2f}",
                    f"{1e6 * r['main_cpu']:.0f}",
                    f"{1e6 * r['worker_cpu']:.0f}",
                    "-" if kind == "in-process" else f"{1e6 * r['wait']:.0f}",
                    "-" if kind == "in-process" else f"{1e6 * r['trip']:.0f}",
                    "-" if kind == "in-process" else f"{r['imbalance']:.3f}",
                    f"{r['startup']:.1f}",
                    f"{r['sync']:.0f}",
                ]
            )
    print_table(
        f"Vector env steps/s, random actions ({DEPTH[0]}x{DEPTH[1]} depth, sos-procedural-v1 "
        f"test episodes, inspection, median of {REPEATS} x {STEPS} vector steps, "
        f"{os.cpu_count()} cores, load average {load_before:.1f} at the start)",
        [
            "envs",
            "vector env",
            "env steps/s",
            "vs in-process",
            "vs 1 worker",
            "main CPU us / env step",
            "workers' CPU us / env step",
            "a worker's wait for the slowest, us / env step",
            "round trip beyond the slowest share, us / env step",
            "slowest share's CPU / mean",
            "start-up s (built, scenes loaded, reset)",
            "round trip us (get_attr)",
        ],
        rows,
    )
    for n, by_kind in results.items():
        # the model of docs/performance.md: a vector step of n envs over N workers takes
        # W / N (the workers, in parallel) + M (the main process, serial): 2 workers on 2
        # idle cores go (W + M) / (W / 2 + M) times as fast as one, and (W + M) / (f W / 2 +
        # M) where the slowest of the 2 shares costs f times their mean (its CPU, measured)
        w, m = by_kind["1"]["worker_cpu"], by_kind["1"]["main_cpu"]
        f = by_kind["2"]["imbalance"]
        print(
            f"\n{n} envs, 1 worker: W = {1e6 * w:.0f} us and M = {1e6 * m:.0f} us of CPU per "
            f"env step: 2 workers on 2 idle cores should give {(w + m) / (w / 2 + m):.2f}x, "
            f"{(w + m) / (f * w / 2 + m):.2f}x with the shares' imbalance (f = {f:.3f}), "
            f"and the main process saturates at {w / max(m, 1e-9):.0f} busy workers"
        )
        for kind in WORKERS:
            r = by_kind[str(kind)]
            print(
                f"{n} envs, {kind} worker(s): {r['threads']:.0f} threads in all, "
                f"{r['thread_cpu']:.2f} CPU s in threads other than the workers' main ones "
                "while measured"
            )
    print_table(
        "Start-up of 2 workers (8 envs) by start method: seconds to a reset vector env",
        ["start method", "seconds"],
        [[m, f"{s:.1f}"] for m, s in methods.items()],
    )
    print(
        "\nControl, CPU per piece of work in 2 processes at once / 1 alone: "
        + ", ".join(f"{kind} {ratio:.2f}x" for kind, ratio in control.items())
        + " (the workers' CPU per env step, 2 workers / 1: "
        + ", ".join(
            f"{r['2']['worker_cpu'] / r['1']['worker_cpu']:.2f}x ({n} envs)"
            for n, r in results.items()
        )
        + ")"
    )
    print(f"\n(bench_vecenv ran {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
