"""Generation speed: episodes/s on one core, and the ground-truth cost per episode as a ratio to
one full-grid fast-marching field on the same scene.

Run: `make bench` or `.venv/bin/python -m benchmarks.bench_generate`.
"""

from __future__ import annotations

import functools

import numpy as np

from sos_bench.datasets import load_recipe
from sos_bench.geodesics import distance_field
from sos_bench.groundtruth import ground_truth
from sos_bench.raycast import RayCaster
from sos_bench.scenes import load_scene

from .common import grid_and_episodes, median_seconds, print_table

SCENES = 4
EPISODES = 15


def main() -> None:
    split = load_recipe("sos-procedural-v1").split("val")
    rows, total_eps, total_s = [], 0, 0.0
    for scene_arg in split.scenes[:SCENES]:
        scene = load_scene(scene_arg)
        grid, episodes, t_grid, t_sample = grid_and_episodes(scene, EPISODES)
        total_eps += len(episodes)
        total_s += t_grid + t_sample
        caster = RayCaster.from_scene(scene)
        gt_s = [
            median_seconds(
                functools.partial(
                    ground_truth, grid, caster, e.start_position[:2], e.target_position
                ),
                3,
            )
            for e in episodes[:6]
        ]
        fmm_s = median_seconds(
            functools.partial(distance_field, grid, episodes[0].start_position[:2]), 5
        )
        rows.append(
            [
                scene_arg,
                f"{grid.shape[0]}x{grid.shape[1]}",
                f"{t_grid:.2f}",
                f"{len(episodes) / t_sample:.1f}",
                f"{np.median(gt_s) * 1e3:.0f}",
                f"{fmm_s * 1e3:.0f}",
                f"{np.median(gt_s) / fmm_s:.2f}",
            ]
        )
    print_table(
        "Episode generation, one process (sos-procedural-v1 val scenes)",
        [
            "scene",
            "grid",
            "grid s",
            "episodes/s (sampling)",
            "ground truth ms/episode",
            "full-grid FMM ms",
            "ratio (goal <= 3)",
        ],
        rows,
    )
    print(
        f"\nOverall, grid included: {total_eps / total_s:.2f} episodes/s per core "
        f"({total_eps} episodes in {total_s:.1f} s)"
    )


if __name__ == "__main__":
    main()
