"""Generation speed: episodes/s on one core, and the ground-truth cost per episode as a ratio to
one full-grid fast-marching field on the same scene; and the limited marches of the sampler
(the ratio pre-check in a box, first to 1.15 x the straight distance; the ground truth's fields
to the pre-check's distance) against the whole marches they replace, same values checked.

Run: `make bench` or `.venv/bin/python -m benchmarks.bench_generate` (about 2 minutes).
"""

from __future__ import annotations

import functools
import time

import numpy as np

from sos_bench import marching
from sos_bench.datasets import load_recipe
from sos_bench.episodes.sampling import EpisodeSampler
from sos_bench.geodesics import _GridData, distance_field
from sos_bench.grid import window_around
from sos_bench.groundtruth import ground_truth
from sos_bench.raycast import RayCaster
from sos_bench.scenes import load_scene

from .common import grid_and_episodes, median_seconds, print_table

SCENES = 4
EPISODES = 15
LIMITED_SCENES = ("procedural-v2:3000", "procedural:3004")
LIMITED_PAIRS = 150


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
    limited_marches()


def whole_window_precheck(sampler: EpisodeSampler, s_xy, euclid: float, cell) -> float:
    """The pre-check as it was: one march over S's island in the window, to the limit."""
    p, grid = sampler.params, sampler.grid
    window, (r0, c0) = window_around(grid, s_xy, p.max_distance * p.max_ratio + 0.5)
    gd = _GridData(window)
    u = gd.to_cells(s_xy)
    island = gd.labels == gd.labels[int(u[1]), int(u[0])]
    limit = (p.max_ratio * 1.01 * euclid + grid.resolution) / grid.resolution
    d = marching.point_field_on(window, u, island, (0, gd.h, 0, gd.w), limit)[0]
    return float(d[cell[0] - r0, cell[1] - c0] * grid.resolution)


def limited_marches() -> None:
    """CPU seconds of the pre-check and of the ground truth of random pairs of the sampling
    distances, the whole marches against the limited ones (interleaved; values compared)."""
    rows = []
    for scene_arg in LIMITED_SCENES:
        scene = load_scene(scene_arg)
        sampler = EpisodeSampler(scene, compute_grid_quiet(scene))
        grid, p = sampler.grid, sampler.params
        rng = np.random.default_rng(0)
        pre = [0.0, 0.0]
        truth = [0.0, 0.0]
        pairs = truths = 0
        while pairs < LIMITED_PAIRS:
            s_cell = sampler.draw_start(rng)
            target, t_cell = sampler.draw_point_target(rng, s_cell)
            s_xy, t_xy = grid.cell_centers(*s_cell), grid.cell_centers(*t_cell)
            euclid = float(np.hypot(*(t_xy - s_xy)))
            if not p.min_distance <= euclid <= p.max_distance:
                continue
            pairs += 1
            t0 = time.process_time()
            old = whole_window_precheck(sampler, s_xy, euclid, t_cell)
            t1 = time.process_time()
            new = sampler._precheck_distance(s_xy, euclid, t_cell)
            t2 = time.process_time()
            assert old == new or (np.isinf(old) and np.isinf(new)), (scene_arg, old, new)
            pre[0] += t1 - t0
            pre[1] += t2 - t1
            if not np.isfinite(new) or truths >= 12:
                continue
            truths += 1
            caster = sampler.caster
            t0 = time.process_time()
            a = ground_truth(grid, caster, s_xy, target)
            t1 = time.process_time()
            b = ground_truth(grid, caster, s_xy, target, reach=new)
            t2 = time.process_time()
            for x, y in ((a.inspection, b.inspection), (a.navigation, b.navigation)):
                assert (x is None) == (y is None)
                assert x is None or (y is not None and np.array_equal(x.points, y.points))
            truth[0] += t1 - t0
            truth[1] += t2 - t1
        rows.append(
            [
                scene_arg,
                f"{1e3 * pre[0] / pairs:.1f}",
                f"{1e3 * pre[1] / pairs:.1f}",
                f"{pre[0] / pre[1]:.2f}",
                f"{1e3 * truth[0] / truths:.0f}",
                f"{1e3 * truth[1] / truths:.0f}",
                f"{truth[0] / truth[1]:.2f}",
            ]
        )
    print_table(
        f"Limited marches ({LIMITED_PAIRS} pairs at the sampling distances per scene, CPU ms, "
        "same values: yes)",
        [
            "scene",
            "pre-check, whole window",
            "pre-check, limited",
            "ratio",
            "ground truth, whole island",
            "ground truth, limited",
            "ratio",
        ],
        rows,
    )


def compute_grid_quiet(scene):
    from sos_bench.grid import compute_grid, quiet_grids

    with quiet_grids(True):
        return compute_grid(scene)


if __name__ == "__main__":
    main()
