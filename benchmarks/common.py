"""Helpers shared by the benchmarks: timing by repeated runs, medians, a plain table."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np

from sos_bench.episodes.sampling import SamplingParameters, sample_scene_episodes
from sos_bench.episodes.schema import Episode
from sos_bench.grid import Grid, compute_grid
from sos_bench.scenes.scene import Scene


def best_rate(
    fn: Callable[[], object], items: int, repeats: int = 5, min_time: float = 0.3
) -> float:
    """Median over `repeats` of items/s, each measurement looping fn() for at least min_time."""
    rates = []
    for _ in range(repeats):
        n, start = 0, time.perf_counter()
        while True:
            fn()
            n += 1
            elapsed = time.perf_counter() - start
            if elapsed >= min_time:
                break
        rates.append(items * n / elapsed)
    return statistics.median(rates)


def median_seconds(fn: Callable[[], object], repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def print_table(title: str, header: list[str], rows: list[list]) -> None:
    print(f"\n## {title}\n")
    print("| " + " | ".join(header) + " |")
    print("|" + "|".join("---" for _ in header) + "|")
    for row in rows:
        print("| " + " | ".join(str(c) for c in row) + " |")


def grid_and_episodes(
    scene: Scene, episodes: int, clock: Callable[[], float] = time.perf_counter
) -> tuple[Grid, list[Episode], float, float]:
    """(grid, episodes, grid seconds (wall), sampling seconds (by clock)) for one scene: the
    grid, then `episodes` sampled from SeedSequence(0) with the default parameters."""
    t0 = time.perf_counter()
    grid = compute_grid(scene)
    t_grid = time.perf_counter() - t0
    t0 = clock()
    drawn, _ = sample_scene_episodes(
        scene, grid, episodes, np.random.SeedSequence(0), "bench", SamplingParameters()
    )
    return grid, drawn, t_grid, clock() - t0
