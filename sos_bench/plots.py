"""Top-down pictures of grids (and, later, episodes and trajectories), written with matplotlib."""

from __future__ import annotations

import numpy as np

FREE_GREY = (0.62, 0.62, 0.62)
OBSTACLE_WHITE = (1.0, 1.0, 1.0)
NO_FLOOR = (0.15, 0.15, 0.17)
ERODED = (0.80, 0.80, 0.80)
ISLAND_TINTS = [(0.55, 0.68, 0.85), (0.85, 0.65, 0.50), (0.60, 0.80, 0.60), (0.80, 0.60, 0.80),
                (0.85, 0.80, 0.50), (0.55, 0.80, 0.80)]


def grid_rgb(grid) -> np.ndarray:
    """float [H, W, 3]: the main island grey, other islands tinted, obstacles white, eroded
    margin light grey, no floor dark. Row 0 is the smallest y (flip for display)."""
    img = np.empty(grid.shape + (3,), dtype=float)
    img[:] = NO_FLOOR
    img[grid.floor & ~grid.occupied] = ERODED
    img[grid.occupied] = OBSTACLE_WHITE
    img[grid.islands == 1] = FREE_GREY
    for k in range(2, grid.island_count + 1):
        img[grid.islands == k] = ISLAND_TINTS[(k - 2) % len(ISLAND_TINTS)]
    return img


def new_top_down_axes(grid, title: str | None = None):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    (x0, y0), (x1, y1) = grid.extent
    aspect = (y1 - y0) / max(x1 - x0, 1e-9)
    width = 8.0
    fig, ax = plt.subplots(figsize=(width, max(3.0, min(14.0, width * aspect)) + 0.6))
    ax.imshow(grid_rgb(grid), origin="lower", extent=(x0, x1, y0, y1), interpolation="nearest")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title, fontsize=10)
    add_scale_bar(ax, x1 - x0)
    return fig, ax


def add_scale_bar(ax, span: float) -> None:
    from matplotlib.offsetbox import AnchoredOffsetbox, AuxTransformBox
    from matplotlib.patches import Rectangle
    from matplotlib.text import Text

    length = _nice_length(span / 5.0)
    box = AuxTransformBox(ax.transData)
    box.add_artist(Rectangle((0, 0), length, span * 0.006, color="black"))
    box.add_artist(Text(length / 2, span * 0.012, f"{length:g} m", ha="center", va="bottom",
                        fontsize=9))
    ax.add_artist(AnchoredOffsetbox(loc="lower right", child=box, frameon=True, pad=0.4,
                                    borderpad=0.6))


def _nice_length(x: float) -> float:
    exp = np.floor(np.log10(max(x, 1e-9)))
    for m in (5, 2, 1):
        if m * 10**exp <= x:
            return float(m * 10**exp)
    return float(10**exp)


def save_figure(fig, path) -> None:
    """Write the figure atomically (PNG unless the suffix says otherwise) and close it."""
    from pathlib import Path

    import matplotlib.pyplot as plt

    from .io_utils import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format=path.suffix.lstrip(".") or "png")
    plt.close(fig)


def save_grid_picture(grid, path, title: str | None = None) -> None:
    fig, _ = new_top_down_axes(grid, title)
    save_figure(fig, path)


def save_depth_png(depth: np.ndarray, max_depth: float, path) -> None:
    """A depth image as a greyscale PNG: near is dark, max_depth is white."""
    from PIL import Image

    from .io_utils import atomic_path

    img = np.clip(np.asarray(depth, dtype=np.float64) / max_depth, 0.0, 1.0)
    with atomic_path(path) as tmp:
        Image.fromarray((img * 255).round().astype(np.uint8), mode="L").save(tmp, format="PNG")
