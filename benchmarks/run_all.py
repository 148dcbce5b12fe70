"""`make bench`: every benchmark in turn; markdown tables on stdout (paste into
docs/performance.md)."""

from __future__ import annotations

import importlib
import platform
import sys
import time

BENCHMARKS = [
    "benchmarks.bench_render",
    "benchmarks.bench_generate",
    "benchmarks.bench_harness",
    "benchmarks.bench_batch",
    "benchmarks.bench_train",
    "benchmarks.bench_vecenv",
    "benchmarks.bench_scale",
    "benchmarks.bench_report",
    "benchmarks.bench_rosmaps",
    "benchmarks.bench_tours",
]


def main() -> None:
    print(
        f"# sos-bench benchmarks ({time.strftime('%Y-%m-%d')}, Python {platform.python_version()}, "
        f"{platform.machine()})"
    )
    only = sys.argv[1:]
    for name in BENCHMARKS:
        if only and not any(o in name for o in only):
            continue
        importlib.import_module(name).main()


if __name__ == "__main__":
    main()
