"""The shortest tour (sos_bench/tours.py): seconds per episode for K = 2..5 targets, in units of
one full-grid FMM field (``distance_field`` of the first target's G on the same grid, timed
between the tours so that both share the machine's load).

Episodes: on scenes of the committed sos-procedural-v2 test split, the start of the scene's first
episode and the targets of its first K episodes (those whose G meets the start's island).
Run: `make bench` or `.venv/bin/python -m benchmarks.bench_tours`.
"""

from __future__ import annotations

import functools
import time
from pathlib import Path

import numpy as np

from sos_bench.cache import CacheSettings
from sos_bench.context import SceneContext
from sos_bench.episodes.io import read_episodes
from sos_bench.episodes.resolve import load_episode_scene
from sos_bench.geodesics import distance_field
from sos_bench.seeded_fields import centre_graph, seeded_distance_field
from sos_bench.tours import shortest_tour
from sos_bench.visibility import candidate_set

from .common import median_seconds, print_table

SPLIT = Path(__file__).resolve().parents[1] / "datasets" / "sos-procedural-v2" / "test.parquet"
SCENES = 3
KS = (2, 3, 4, 5)


def main() -> None:
    episodes, meta = read_episodes(SPLIT)
    rows = []
    for scene_id in sorted({e.scene_id for e in episodes})[:SCENES]:
        context = SceneContext.from_scene(
            load_episode_scene(meta, scene_id), meta.spec, cache=CacheSettings.from_env()
        )
        grid = context.grid
        mine = [e for e in episodes if e.scene_id == scene_id]
        start = mine[0].start_position[:2]
        (r,), (c,) = grid.world_to_cell(start[None])
        region = grid.islands == grid.islands[r, c]
        sets = [candidate_set(grid, context.caster, e.target_position, context.spec) for e in mine]
        sets = [g for g in sets if (g & region).any()][: max(KS)]
        fmm = functools.partial(distance_field, grid, sets[0])
        graph_s = median_seconds(functools.partial(centre_graph, grid, region), 3)
        graph = centre_graph(grid, region)
        seeded_s = median_seconds(
            functools.partial(
                seeded_distance_field, grid, sets[0], np.zeros(grid.shape), graph=graph
            ),
            3,
        )
        unit = median_seconds(fmm, 5)
        row = [scene_id, f"{int(region.sum())}", f"{unit * 1e3:.0f}", f"{graph_s / unit:.1f}"]
        row.append(f"{seeded_s / unit:.1f}")
        for k in KS:
            if len(sets) < k:
                row.append("-")
                continue
            t0 = time.perf_counter()
            tour = shortest_tour(grid, start, sets[:k])
            seconds = time.perf_counter() - t0
            unit = (unit + median_seconds(fmm, 3)) / 2
            assert tour is not None
            row.append(f"{seconds / unit:.0f} ({2**k - 1} fields, {tour.length:.1f} m)")
        rows.append(row)
    print_table(
        "Shortest tour: seconds per episode in units of one full-grid FMM field",
        ["scene", "free cells", "FMM field (ms)", "graph", "seeded field"]
        + [f"K = {k}" for k in KS],
        rows,
    )


if __name__ == "__main__":
    main()
