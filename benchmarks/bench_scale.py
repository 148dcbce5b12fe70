"""Scale: generation episodes/s with 1 and 2 local workers and with Ray on 2 CPUs, the per-core
rate on real buildings, the grid cache, and the cluster extrapolation for HM3D-sized sets.

Everything runs the real `generate_episode_set` (parts, merge, atomic write) with the grid cache
off, so every scene computes its grid as on a first run. Worker start-up (spawned processes
importing sos_bench, Ray workers importing it on their first task) is included; starting the Ray
runtime itself is reported apart (on a cluster it is already running).

Run: `make bench` or `.venv/bin/python -m benchmarks.bench_scale`.
"""

from __future__ import annotations

import functools
import os
import resource
import tempfile
import time
from pathlib import Path
from types import ModuleType

import numpy as np

from sos_bench.cache import CacheSettings, cached_grid
from sos_bench.datasets import load_recipe
from sos_bench.episodes import file_sha256
from sos_bench.episodes.generate import generate_episode_set, scene_jobs
from sos_bench.episodes.sampling import SamplingParameters
from sos_bench.executors import Executor, LocalExecutor, RayExecutor
from sos_bench.scenes import load_scene

from .common import grid_and_episodes, median_seconds, print_table

SCENES = 4
EPISODES = 15
REAL = [
    "aws_small_house_3d/small_house_collision.glb",
    "aws_hospital_3d/hospital_floor1_collision.glb",
]
REAL_EPISODES = 8
REPEATS = 2
HM3D_SCENES, HM3D_EPISODES = 800, 10_000


def _cpu_seconds() -> float:
    """CPU time of this process and its finished children (spawned pool workers)."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _generate(executor: Executor, out: Path) -> tuple[float, float]:
    """(wall s, CPU s of this process and its pool workers) of one generation run."""
    split = load_recipe("sos-procedural-v1").split("val")
    jobs = scene_jobs(list(split.scenes[:SCENES]), EPISODES, 0, "bench", SamplingParameters())
    c0, t0 = _cpu_seconds(), time.perf_counter()
    generate_episode_set(
        jobs, out, executor=executor, cache=CacheSettings(enabled=False), progress=False
    )
    return time.perf_counter() - t0, _cpu_seconds() - c0


def main() -> None:
    n = SCENES * EPISODES
    wall: dict[str, list] = {}
    cpu: dict[str, list] = {}
    digests = set()
    labels = ["local, 1 worker", "local, 2 workers", "ray, 2 CPUs"]
    t_init = None
    ray: ModuleType | None
    try:
        import ray as ray_module  # optional (the ray extra): its row is skipped without it

        ray = ray_module
    except ImportError:
        ray = None
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        if ray is not None:
            t0 = time.perf_counter()
            ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
            t_init = time.perf_counter() - t0
        try:
            for rep in range(REPEATS):  # interleaved, so outside load hits every executor alike
                for label in labels:
                    executor: Executor
                    if label.startswith("ray"):
                        if ray is None:
                            continue
                        executor = RayExecutor()
                    else:
                        executor = LocalExecutor(1 if "1 worker" in label else 2)
                    out = tmp / f"{rep}-{labels.index(label)}.parquet"
                    w, c = _generate(executor, out)
                    wall.setdefault(label, []).append(w)
                    cpu.setdefault(label, []).append(c)
                    digests.add(file_sha256(out))
        finally:
            if ray is not None:
                ray.shutdown()
    med = {k: float(np.median(v)) for k, v in wall.items()}
    rows = []
    for label in labels:
        if label not in med:
            rows.append([label, "-", "-", "-", "-", 'not installed: pip install "sos-bench[ray]"'])
            continue
        per_cpu = f"{n / float(np.median(cpu[label])):.2f}" if not label.startswith("ray") else "-"
        rows.append(
            [
                label + (f" (+{t_init:.1f} s runtime start)" if label.startswith("ray") else ""),
                f"{med[label]:.1f}",
                f"{n / med[label]:.2f}",
                per_cpu,
                f"{med['local, 1 worker'] / med[label]:.2f}",
                f"{med['local, 2 workers'] / med[label]:.2f}",
            ]
        )
    print_table(
        f"Generation, {SCENES} sos-procedural-v1 val scenes x {EPISODES} episodes "
        f"({n} episodes, grid cache off, {os.cpu_count()} cores, median of {REPEATS} "
        "interleaved runs)",
        [
            "executor",
            "wall s",
            "episodes/s",
            "episodes per CPU-second",
            "speed-up vs 1 worker",
            "ratio to local, 2 workers",
        ],
        rows,
    )
    print(f"\nSame bytes from every executor and run: {'yes' if len(digests) == 1 else 'NO'}")
    per_core = n / float(np.median(cpu["local, 1 worker"]))

    # per-core rates on real buildings (one process; sampling only, the grid apart)
    real_rows, rates = [], {"procedural (above, 1 worker, CPU time)": per_core}
    real_scenes = load_recipe("sos-real-v1").split("test").scenes
    for rel in REAL:
        path = Path(next((s for s in real_scenes if str(s).endswith(rel)), rel))
        if not path.exists():
            real_rows.append([rel, "-", "-", "-", "scene file missing"])
            continue
        scene = load_scene(str(path))
        grid, episodes, t_grid, t_sample = grid_and_episodes(
            scene, REAL_EPISODES, clock=time.process_time
        )
        rate = len(episodes) / t_sample
        rates[scene.scene_id] = rate
        with tempfile.TemporaryDirectory(prefix="sos-bench-cache-") as cache_root:
            settings = CacheSettings(root=cache_root)
            cached_grid(scene, settings=settings)  # store
            t_load = median_seconds(functools.partial(cached_grid, scene, settings=settings), 5)
        real_rows.append(
            [
                scene.scene_id,
                f"{grid.shape[0]}x{grid.shape[1]}",
                f"{scene.triangle_count:,}",
                f"{rate:.2f}",
                f"{t_grid:.2f} s / {t_load * 1e3:.0f} ms",
            ]
        )
    print_table(
        "Per-core sampling rate on real buildings (one process, CPU time, grid excluded)",
        ["scene", "grid", "triangles", "episodes/s", "grid: compute / cached load"],
        real_rows,
    )

    total = HM3D_SCENES * HM3D_EPISODES
    ext = [
        [name, f"{rate:.2f}", f"{total / rate / 3600:,.0f}", f"{total / rate / 3600 / 64:,.1f}"]
        for name, rate in rates.items()
    ]
    print_table(
        f"Extrapolation: {HM3D_SCENES} scenes x {HM3D_EPISODES:,} episodes "
        f"({total:,} episodes) at a measured per-core rate",
        ["per-core rate from", "episodes/s/core", "CPU-hours", "hours on 64 cores"],
        ext,
    )


if __name__ == "__main__":
    main()
