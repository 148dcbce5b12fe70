"""Draw docs/surface_targets.png: surface targets of the committed sos-surface-v1 test split in
one scene, with their normals, goal sets G, approach points and shortest inspection paths.

Run from the repository root: python docs/make_surface_targets_figure.py
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sos_bench.context import SceneContext
from sos_bench.datasets import load_recipe
from sos_bench.episodes import read_episodes
from sos_bench.episodes.resolve import load_episode_scene
from sos_bench.io_utils import atomic_path
from sos_bench.visibility import candidate_set

SCENE_ID = "procedural-v2-3000"
EPISODES = 4
OUT = Path(__file__).with_name("surface_targets.png")
COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:purple")


def main() -> None:
    episodes, meta = read_episodes(load_recipe("sos-surface-v1").split("test").committed_path)
    chosen = [e for e in episodes if e.scene_id == SCENE_ID][:EPISODES]
    context = SceneContext.from_scene(load_episode_scene(meta, SCENE_ID), meta.spec)
    grid = context.grid
    h, w = grid.shape
    x0, y0 = grid.origin
    extent = (x0, x0 + w * grid.resolution, y0, y0 + h * grid.resolution)
    fig, ax = plt.subplots(figsize=(9, 6.5))
    ax.imshow(
        np.where(grid.free, 1.0, 0.35),
        origin="lower",
        cmap="gray",
        vmin=0,
        vmax=1,
        extent=extent,
        interpolation="nearest",
    )
    for colour, episode in zip(COLOURS, chosen, strict=False):
        G = candidate_set(
            grid, context.caster, episode.target_position, meta.spec, normal=episode.target_normal
        )
        layer = np.zeros((h, w, 4))
        layer[G] = matplotlib.colors.to_rgba(colour, 0.35)
        ax.imshow(layer, origin="lower", extent=extent, interpolation="nearest")
        t, n = episode.target_position, episode.target_normal
        kind = "top" if n[2] > 0.9 else "side"
        ax.plot(
            *t[:2],
            marker="*",
            ms=14,
            color=colour,
            mec="black",
            label=f"{episode.episode_id}: {kind}, {t[2] - grid.floor_height:.2f} m high",
        )
        if kind == "side":
            ax.annotate(
                "",
                xy=t[:2] + 0.8 * n[:2],
                xytext=t[:2],
                arrowprops={"arrowstyle": "->", "color": colour, "lw": 2},
            )
        path = episode.inspection_path
        ax.plot(path[:, 0], path[:, 1], color=colour, lw=1.5)
        ax.plot(*episode.start_position[:2], marker="o", color=colour, mec="black")
        ax.plot(*episode.navigation_path[-1], marker="s", color=colour, mec="black", ms=6)
    pad = 1.0
    pts = np.concatenate(
        [
            np.vstack([e.inspection_path, e.target_position[None, :2], e.navigation_path])
            for e in chosen
        ]
    )
    ax.set_xlim(pts[:, 0].min() - pad, pts[:, 0].max() + pad)
    ax.set_ylim(pts[:, 1].min() - pad, pts[:, 1].max() + pad)
    ax.set_aspect("equal")
    ax.legend(fontsize=8, loc="lower left", framealpha=0.9)
    ax.set_title(f"sos-surface-v1 test, {SCENE_ID}: surface targets", fontsize=10)
    fig.text(
        0.5,
        0.01,
        "star: T (arrow: its normal n_T; a top's points up); shaded: its goal set "
        "G (within 3 m and 60 deg of n_T, in line of sight); circle: start S; line: shortest "
        "inspection path; square: approach point A. Free space white, blocked grey; metres.",
        ha="center",
        fontsize=7,
        wrap=True,
    )
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    with atomic_path(OUT) as tmp:
        fig.savefig(tmp, dpi=80, format="png")


if __name__ == "__main__":
    main()
