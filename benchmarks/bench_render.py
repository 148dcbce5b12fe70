"""Depth rendering frames/s vs raw embreex on the same rays and mesh; time to compute G.

Run: `make bench` or `.venv/bin/python -m benchmarks.bench_render`.
"""

from __future__ import annotations

import functools

import numpy as np

from sos_bench.camera import DepthCamera
from sos_bench.grid import compute_grid
from sos_bench.raycast import RayCaster
from sos_bench.scenes import load_scene
from sos_bench.visibility import candidate_set

from .common import best_rate, median_seconds, print_table

SCENE = "procedural:7"
FRAMES = 16


def main() -> None:
    scene = load_scene(SCENE)
    grid = compute_grid(scene)
    rng = np.random.default_rng(0)
    rows, cols = np.nonzero(grid.free)
    pick = rng.integers(len(rows), size=FRAMES)
    poses = np.column_stack(
        [grid.cell_centers(rows[pick], cols[pick]), rng.uniform(0, 2 * np.pi, FRAMES)]
    )
    caster = RayCaster.from_scene(scene)
    table = []
    for size in (64, 128, 256):
        cam = DepthCamera(scene, width=size, height=size, caster=caster)
        # the exact rays the renderer casts, prepared once for the raw baseline
        d = cam.directions(poses[:, 2]).reshape(-1, 3)
        o = np.empty_like(d)
        o[:, 0] = np.repeat(poses[:, 0].astype(np.float32), size * size)
        o[:, 1] = np.repeat(poses[:, 1].astype(np.float32), size * size)
        o[:, 2] = np.float32(cam.eye_z)
        raw_scene = caster._scene

        ours = functools.partial(cam.render, poses)
        raw = functools.partial(raw_scene.run, o, d, query="DISTANCE")

        # interleave to share the machine's noise between both
        ours_fps, raw_fps = [], []
        for _ in range(3):
            ours_fps.append(best_rate(ours, FRAMES, repeats=3))
            raw_fps.append(best_rate(raw, FRAMES, repeats=3))
        o_fps, r_fps = float(np.median(ours_fps)), float(np.median(raw_fps))
        table.append(
            [
                f"{size}x{size}",
                f"{o_fps:,.0f}",
                f"{r_fps:,.0f}",
                f"{o_fps / r_fps:.2f}",
                f"{o_fps * size * size / 1e6:.1f}",
            ]
        )
    print_table(
        f"Depth rendering on {SCENE} ({scene.triangle_count} triangles), one process",
        ["resolution", "sos-bench frames/s", "raw embreex frames/s", "ratio", "Mrays/s"],
        table,
    )

    # G for targets in a ~20 m scene
    big = load_scene(pick_scene_near(20.0))
    big_grid = compute_grid(big)
    big_caster = RayCaster.from_scene(big)
    rows, cols = np.nonzero(big_grid.free)
    targets = []
    for k in rng.integers(len(rows), size=5):
        xy = big_grid.cell_centers(rows[k], cols[k])
        targets.append([xy[0], xy[1], 1.0])
    secs = [
        median_seconds(functools.partial(candidate_set, big_grid, big_caster, np.array(t)), 3)
        for t in targets
    ]
    sizes = [int(candidate_set(big_grid, big_caster, np.array(t)).sum()) for t in targets]
    ext = big.bounds[1] - big.bounds[0]
    grid_s = median_seconds(lambda: compute_grid(big), 3)
    print_table(
        f"Candidate set G on {big.source} ({ext[0]:.1f} x {ext[1]:.1f} m, "
        f"{big_grid.free.sum():,} navigable cells)",
        ["quantity", "value"],
        [
            ["time to compute G (median of 5 targets)", f"{np.median(secs) * 1e3:.1f} ms"],
            ["|G| (median)", f"{int(np.median(sizes)):,} cells"],
            ["time to compute the grid", f"{grid_s * 1e3:.0f} ms"],
        ],
    )


def pick_scene_near(side: float) -> str:
    """The first procedural seed whose larger side is within 1.5 m of `side`."""
    for seed in range(200):
        s = load_scene(f"procedural:{seed}")
        ext = s.bounds[1] - s.bounds[0]
        if abs(max(ext[0], ext[1]) - side) < 1.5:
            return f"procedural:{seed}"
    return "procedural:0"


if __name__ == "__main__":
    main()
