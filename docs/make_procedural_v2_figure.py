"""Draw docs/procedural_v2.png: plans of a few procedural-v2 seeds, one per family.

Run from the repository root: python docs/make_procedural_v2_figure.py
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import PolyCollection

from sos_bench.scenes.procedural_v2 import PLAN_RESOLUTION, SLAM_MARGIN, procedural_v2_plan

SEEDS = (9, 3, 1, 2)  # apartment, office, hall, slam
OUT = Path(__file__).with_name("procedural_v2.png")


def draw(ax, plan) -> None:
    if plan.state is not None:
        h, w = plan.state.shape
        shade = np.select([plan.state == 0, plan.state == 1], [1.0, 0.0], 0.55)
        ax.imshow(
            shade,
            origin="lower",
            cmap="gray",
            vmin=0,
            vmax=1,
            interpolation="nearest",
            extent=(
                -SLAM_MARGIN,
                w * PLAN_RESOLUTION - SLAM_MARGIN,
                -SLAM_MARGIN,
                h * PLAN_RESOLUTION - SLAM_MARGIN,
            ),
        )
    else:
        walls = [np.array(s.polygon) for s in plan.solids if s.kind == "wall"]
        pieces = sorted((s for s in plan.solids if s.kind != "wall"), key=lambda s: s.z1)
        ax.add_collection(PolyCollection(walls, facecolors="black", edgecolors="none"))
        ax.add_collection(
            PolyCollection(
                [np.array(s.polygon) for s in pieces],
                array=np.array([s.z1 for s in pieces]),
                cmap="viridis",
                clim=(0.0, 2.2),
                edgecolors="none",
            )
        )
        ax.set_xlim(-0.3, plan.size[0] + 0.3)
        ax.set_ylim(-0.3, plan.size[1] + 0.3)
    ax.set_aspect("equal")
    ax.set_title(f"procedural-v2:{plan.seed} ({plan.family})", fontsize=9)
    ax.tick_params(labelsize=7)


def main() -> None:
    fig, axes = plt.subplots(2, 2, figsize=(9, 7.5))
    for ax, seed in zip(axes.ravel(), SEEDS, strict=True):
        draw(ax, procedural_v2_plan(seed))
    fig.text(
        0.5,
        0.01,
        "plan frame, metres; furniture coloured by height (dark: low, yellow: "
        "2.2 m), walls black; SLAM map: free white, occupied black, unknown grey",
        ha="center",
        fontsize=8,
    )
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(OUT, dpi=80)


if __name__ == "__main__":
    main()
