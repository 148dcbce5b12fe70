"""ROS maps: seconds to load each shared map (read, classify, build the wall-block mesh), against
the 5 s budget a map load had as a test assert (moved here: a wall-clock bound belongs in a
benchmark; tests/test_rosmaps.py keeps what the load must produce).

Run: `make bench` or `.venv/bin/python -m benchmarks.bench_rosmaps`.
"""

from __future__ import annotations

from sos_bench.datasets import shared_scenes_dir
from sos_bench.scenes.rosmaps import load_ros_map

from .common import median_seconds, print_table

BUDGET_S = 5.0
"""s: what loading one map may take on the 2-core CI machine (the former test's bound)."""
REPEATS = 3


def main() -> None:
    folder = shared_scenes_dir()
    maps = sorted(folder.glob("*/*.yaml"))
    if not maps:
        raise SystemExit(f"no ROS maps in {folder}: set SOS_BENCH_SCENES_DIR")
    rows = []
    for path in maps:
        scene = load_ros_map(path)
        seconds = median_seconds(lambda path=path: load_ros_map(path), repeats=REPEATS)
        rows.append(
            [
                str(path.relative_to(folder)),
                f"{scene.triangle_count:,}",
                f"{seconds:.2f}",
                f"{seconds / BUDGET_S:.2f}",
            ]
        )
    print_table(
        f"ROS map loading (median of {REPEATS}; budget {BUDGET_S:g} s a map)",
        ["map", "triangles", "load s", "load / budget"],
        rows,
    )


if __name__ == "__main__":
    main()
