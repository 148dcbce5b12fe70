"""Helpers shared by the benchmarks: timing by repeated runs, medians, a plain table."""

from __future__ import annotations

import statistics
import time


def best_rate(fn, items: int, repeats: int = 5, min_time: float = 0.3) -> float:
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


def median_seconds(fn, repeats: int = 5) -> float:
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
