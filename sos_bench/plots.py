"""Top-down pictures of grids, episodes and trajectories, written with matplotlib."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:  # matplotlib is imported only when a picture is drawn
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .episodes.schema import Episode
    from .episodes.tour_schema import TourEpisode
    from .grid import Grid

FREE_GREY = (0.62, 0.62, 0.62)
OBSTACLE_WHITE = (1.0, 1.0, 1.0)
NO_FLOOR = (0.15, 0.15, 0.17)
ERODED = (0.80, 0.80, 0.80)
ISLAND_TINTS = [
    (0.55, 0.68, 0.85),
    (0.85, 0.65, 0.50),
    (0.60, 0.80, 0.60),
    (0.80, 0.60, 0.80),
    (0.85, 0.80, 0.50),
    (0.55, 0.80, 0.80),
]


def grid_rgb(grid: Grid) -> np.ndarray:
    """float [H, W, 3]: the main island grey, other islands tinted, obstacles white, eroded
    margin light grey, no floor dark. Row 0 is the smallest y (flip for display)."""
    img = np.empty((*grid.shape, 3), dtype=float)
    img[:] = NO_FLOOR
    img[grid.floor & ~grid.occupied] = ERODED
    img[grid.occupied] = OBSTACLE_WHITE
    img[grid.islands == 1] = FREE_GREY
    for k in range(2, grid.island_count + 1):
        img[grid.islands == k] = ISLAND_TINTS[(k - 2) % len(ISLAND_TINTS)]
    return img


def new_top_down_axes(
    grid: Grid, title: str | None = None, *, ax: Axes | None = None
) -> tuple[Figure, Axes]:
    """(figure, axes) showing the grid top-down; on ``ax`` when given (e.g. one panel of a
    video), else on a new figure sized to the grid."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    (x0, y0), (x1, y1) = grid.extent
    aspect = (y1 - y0) / max(x1 - x0, 1e-9)
    width = 8.0
    if ax is None:
        fig, ax = plt.subplots(figsize=(width, max(3.0, min(14.0, width * aspect)) + 0.6))
    else:
        from matplotlib.figure import Figure

        parent = ax.figure
        if not isinstance(parent, Figure):
            raise ValueError("ax must belong to a figure of its own, not to a subfigure")
        fig = parent
    ax.imshow(grid_rgb(grid), origin="lower", extent=(x0, x1, y0, y1), interpolation="nearest")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title, fontsize=10)
    add_scale_bar(ax, x1 - x0)
    return fig, ax


def add_scale_bar(ax: Axes, span: float) -> None:
    from matplotlib.offsetbox import AnchoredOffsetbox, AuxTransformBox
    from matplotlib.patches import Rectangle
    from matplotlib.text import Text

    length = _nice_length(span / 5.0)
    box = AuxTransformBox(ax.transData)
    box.add_artist(Rectangle((0, 0), length, span * 0.006, color="black"))
    box.add_artist(
        Text(length / 2, span * 0.012, f"{length:g} m", ha="center", va="bottom", fontsize=9)
    )
    ax.add_artist(
        AnchoredOffsetbox(loc="lower right", child=box, frameon=True, pad=0.4, borderpad=0.6)
    )


def _nice_length(x: float) -> float:
    exp = np.floor(np.log10(max(x, 1e-9)))
    for m in (5, 2, 1):
        if m * 10**exp <= x:
            return float(m * 10**exp)
    return float(10**exp)


def save_figure(fig: Figure, path: str | Path) -> None:
    """Write the figure atomically (PNG unless the suffix says otherwise) and close it."""
    import matplotlib.pyplot as plt

    from .io_utils import atomic_path

    target = Path(path)
    with atomic_path(target) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format=target.suffix.lstrip(".") or "png")
    plt.close(fig)


def save_grid_picture(grid: Grid, path: str | Path, title: str | None = None) -> None:
    fig, _ = new_top_down_axes(grid, title)
    save_figure(fig, path)


def save_depth_png(depth: npt.ArrayLike, max_depth: float, path: str | Path) -> None:
    """A depth image as a greyscale PNG: near is dark, max_depth is white."""
    from PIL import Image

    from .io_utils import atomic_path

    img = np.clip(np.asarray(depth, dtype=np.float64) / max_depth, 0.0, 1.0)
    with atomic_path(path) as tmp:
        Image.fromarray((img * 255).round().astype(np.uint8), mode="L").save(tmp, format="PNG")


INSPECTION_PURPLE = "#7b2cbf"
NAVIGATION_ORANGE = "#f08c00"
NAVIGATION_PINK = "#ff5fa2"
VISIBLE_BLUE = (0.68, 0.85, 1.0)
TRAJECTORY_COLOURS = ["#1b9e77", "#d95f02", "#1f78b4", "#e7298a", "#66a61e", "#a6761d"]


def split_polyline(points: npt.ArrayLike, at: float) -> tuple[np.ndarray, np.ndarray]:
    """The polyline cut at arc length `at`: (before [.., 2], after [.., 2]); the cut point is
    in both."""
    points = np.asarray(points, dtype=np.float64)
    seg = np.diff(points, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    if not np.isfinite(at) or at >= cum[-1]:
        return points, points[-1:]
    k = int(np.clip(np.searchsorted(cum, at, side="right") - 1, 0, len(seg) - 1))
    frac = (at - cum[k]) / lengths[k] if lengths[k] > 0 else 0.0
    cut = points[k] + seg[k] * frac
    return np.vstack([points[: k + 1], cut]), np.vstack([cut, points[k + 1 :]])


NORMAL_ARROW = 0.8
"""m: the length of a surface target's normal arrow in episode pictures."""


def draw_episode(
    ax: Axes,
    grid: Grid,
    episode: Episode | TourEpisode,
    goal_set: np.ndarray,
    *,
    trajectories: Mapping[str, npt.ArrayLike] | None = None,
    fit: Iterable[npt.ArrayLike] = (),
    margin: float = 1.5,
    seen_steps: Mapping[str, Sequence[int]] | None = None,
) -> None:
    """Draw the paper's Fig. 3 on top-down axes (``new_top_down_axes``): cells that see the
    target light blue, shortest inspection path purple, navigation path orange until the
    target is visible and pink after, start (with heading) and target (a surface target with
    its face normal), a scale bar; with
    trajectories ({label: float [K, 2] world xy}), those too (Fig. 4). The view is the
    episode's paths, the trajectories and the points of ``fit`` (arrays [.., 2]) plus margin.

    A tour episode (``TourEpisode``, goal_set then bool [K, H, W], one G_k per target) is drawn
    by ``draw_tour_episode`` (with ``seen_steps``; ignored for a single target)."""
    from .episodes.tour_schema import TourEpisode

    if isinstance(episode, TourEpisode):
        draw_tour_episode(
            ax,
            grid,
            episode,
            goal_set,
            trajectories=trajectories,
            seen_steps=seen_steps,
            fit=fit,
            margin=margin,
        )
        return
    img = grid_rgb(grid)
    img[goal_set & grid.free] = VISIBLE_BLUE
    ax.images[0].set_data(img)
    s, t = episode.start_position, episode.target_position
    before, after = split_polyline(episode.navigation_path, episode.navigation_visible_length)
    ax.plot(*before.T, color=NAVIGATION_ORANGE, lw=2.2, label="navigation path (target hidden)")
    ax.plot(*after.T, color=NAVIGATION_PINK, lw=2.2, label="navigation path (target visible)")
    ax.plot(
        *episode.inspection_path.T,
        color=INSPECTION_PURPLE,
        lw=2.6,
        label=f"shortest inspection path ({episode.inspection_path_length:.2f} m)",
    )
    for k, (label, xy) in enumerate((trajectories or {}).items()):
        xy = np.asarray(xy, dtype=np.float64)
        ax.plot(
            *xy.T,
            color=TRAJECTORY_COLOURS[k % len(TRAJECTORY_COLOURS)],
            lw=1.6,
            ls="--",
            marker=".",
            ms=3,
            label=label,
        )
    ax.plot(s[0], s[1], "o", color="#2b8a3e", ms=9, label="start")
    ax.annotate(
        "",
        xy=(s[0] + 0.6 * np.cos(episode.start_yaw), s[1] + 0.6 * np.sin(episode.start_yaw)),
        xytext=(s[0], s[1]),
        arrowprops=dict(arrowstyle="->", color="#2b8a3e", lw=2),
    )
    ax.plot(
        t[0],
        t[1],
        "*",
        color="#c92a2a",
        ms=16,
        label=f"target (h = {t[2] - grid.floor_height:.2f} m)",
    )
    normal = episode.surface_normal
    if normal is not None:
        # the face a surface target is read from, seen from above (its horizontal part)
        tip = t[:2] + NORMAL_ARROW * np.asarray(normal[:2], dtype=np.float64)
        ax.plot(*np.stack([t[:2], tip]).T, color="#c92a2a", lw=2.4, label="target's face normal")
        ax.annotate(
            "",
            xy=tuple(tip),
            xytext=(t[0], t[1]),
            arrowprops=dict(arrowstyle="->", color="#c92a2a", lw=2.4),
        )
    g = episode.inspection_goal
    ax.plot(g[0], g[1], "D", color=INSPECTION_PURPLE, ms=6)
    blocks: list[npt.ArrayLike] = [
        episode.navigation_path,
        episode.inspection_path,
        [s[:2]],
        [t[:2]],
        *(np.asarray(v, float).reshape(-1, 2) for v in (trajectories or {}).values()),
        *(np.asarray(v, float).reshape(-1, 2) for v in fit),
    ]
    pts = np.vstack(blocks)
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    for artist in list(ax.artists):
        artist.remove()
    add_scale_bar(ax, hi[0] - lo[0])
    ax.legend(loc="upper left", fontsize=7, framealpha=0.9)


TARGET_COLOURS = ["#c92a2a", "#e67700", "#0c8599", "#a61e4d", "#5c940d"]
"""Colour of target k of a tour (and, paler, of its G_k), cycled past five."""
SEVERAL_BLUE = (0.45, 0.62, 0.90)
"""Cells that see more than one target of a tour."""


def _pale(colour: str, amount: float = 0.62) -> np.ndarray:
    from matplotlib.colors import to_rgb

    return amount * np.ones(3) + (1.0 - amount) * np.asarray(to_rgb(colour))


def _fit_view(ax: Axes, blocks: Sequence[npt.ArrayLike], margin: float) -> None:
    pts = np.vstack([np.asarray(b, dtype=np.float64).reshape(-1, 2) for b in blocks])
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    for artist in list(ax.artists):
        artist.remove()
    add_scale_bar(ax, hi[0] - lo[0])


def draw_tour_episode(
    ax: Axes,
    grid: Grid,
    episode: TourEpisode,
    goal_sets: npt.ArrayLike,
    *,
    trajectories: Mapping[str, npt.ArrayLike] | None = None,
    seen_steps: Mapping[str, Sequence[int]] | None = None,
    fit: Iterable[npt.ArrayLike] = (),
    margin: float = 1.5,
) -> None:
    """Draw a tour episode on top-down axes (``new_top_down_axes``): each target T_k (a star
    numbered k + 1, in its colour; a surface target with its face normal) and its candidate set
    G_k (bool [K, H, W]; its cells tinted the target's pale colour, cells that see several
    targets blue), the shortest tour (purple, its goals as diamonds) with its length and order,
    the start with its heading and a scale bar; with trajectories ({label: float [N, 2] world
    xy}), those dashed, and with seen_steps ({label: per target the step it was first seen, -1
    if never}, the results rows' ``first_seen_steps``) a ring in the target's colour at the
    trajectory's point of that step. The view is fitted as in ``draw_episode``."""
    sets = np.asarray(goal_sets, dtype=bool).reshape(-1, *grid.shape)
    targets = np.asarray(episode.target_positions, dtype=np.float64)
    colours = [TARGET_COLOURS[k % len(TARGET_COLOURS)] for k in range(len(targets))]
    img = grid_rgb(grid)
    for k, g in enumerate(sets):
        img[g & grid.free] = _pale(colours[k])
    several = (sets.sum(axis=0) > 1) & grid.free
    img[several] = SEVERAL_BLUE
    ax.images[0].set_data(img)
    if several.any():
        ax.fill([], [], color=SEVERAL_BLUE, label="cells that see several targets")
    order = " → ".join(f"T{k + 1}" for k in episode.tour_order)
    ax.plot(
        *episode.tour_path.T,
        color=INSPECTION_PURPLE,
        lw=2.6,
        label=f"shortest tour ({episode.tour_length:.2f} m: {order})",
    )
    goals = np.asarray(episode.tour_goals, dtype=np.float64).reshape(-1, 2)
    ax.plot(*goals.T, "D", color=INSPECTION_PURPLE, ms=6, ls="none")
    for j, (label, xy) in enumerate((trajectories or {}).items()):
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        colour = TRAJECTORY_COLOURS[j % len(TRAJECTORY_COLOURS)]
        ax.plot(*xy.T, color=colour, lw=1.6, ls="--", marker=".", ms=3, label=label)
        for k, step in enumerate((seen_steps or {}).get(label, ())):
            if 0 <= int(step) < len(xy):
                x, y = xy[int(step)]
                ax.plot(x, y, "o", mfc="none", mec=colours[k], mew=2.2, ms=11, zorder=5)
                ax.annotate(
                    f"{k + 1}",
                    (x, y),
                    xytext=(5, 5),
                    textcoords="offset points",
                    color=colours[k],
                    fontsize=8,
                    fontweight="bold",
                )
    s = episode.start_position
    ax.plot(s[0], s[1], "o", color="#2b8a3e", ms=9, label="start")
    ax.annotate(
        "",
        xy=(s[0] + 0.6 * np.cos(episode.start_yaw), s[1] + 0.6 * np.sin(episode.start_yaw)),
        xytext=(s[0], s[1]),
        arrowprops=dict(arrowstyle="->", color="#2b8a3e", lw=2),
    )
    normals = episode.target_surface_normals
    for k, t in enumerate(targets):
        ax.plot(
            t[0],
            t[1],
            "*",
            color=colours[k],
            mec="black",
            mew=0.5,
            ms=15,
            label=f"T{k + 1} (h = {t[2] - grid.floor_height:.2f} m; {int(sets[k].sum())} cells "
            "see it)",
        )
        ax.annotate(
            f"T{k + 1}", (t[0], t[1]), xytext=(6, -12), textcoords="offset points", fontsize=8
        )
        normal = normals[k]
        if normal is not None:
            tip = t[:2] + NORMAL_ARROW * np.asarray(normal[:2], dtype=np.float64)
            ax.annotate(
                "",
                xy=tuple(tip),
                xytext=(t[0], t[1]),
                arrowprops=dict(arrowstyle="->", color=colours[k], lw=2.4),
            )
    if (seen_steps or {}) and trajectories:
        ax.plot([], [], "o", mfc="none", mec="black", mew=2.2, ms=9, label="first seen (k)")
    _fit_view(
        ax,
        [
            episode.tour_path,
            [s[:2]],
            targets[:, :2],
            *(np.asarray(v, float).reshape(-1, 2) for v in (trajectories or {}).values()),
            *(np.asarray(v, float).reshape(-1, 2) for v in fit),
        ],
        margin,
    )
    ax.legend(loc="upper left", fontsize=7, framealpha=0.9)


def save_episode_picture(
    grid: Grid,
    episode: Episode | TourEpisode,
    goal_set: np.ndarray,
    path: str | Path,
    *,
    trajectories: Mapping[str, npt.ArrayLike] | None = None,
    title: str | None = None,
    margin: float = 1.5,
    seen_steps: Mapping[str, Sequence[int]] | None = None,
) -> None:
    """``draw_episode`` on new axes, written to ``path``.

    trajectories: optional {label: float [K, 2] world xy} drawn on top (evaluated methods).
    seen_steps: (tour episodes) ``draw_tour_episode``'s markers of when each target was seen.
    """
    fig, ax = new_top_down_axes(grid, title or f"episode {episode.episode_id}")
    draw_episode(
        ax,
        grid,
        episode,
        goal_set,
        trajectories=trajectories,
        seen_steps=seen_steps,
        margin=margin,
    )
    save_figure(fig, path)


def save_learning_curves(
    runs: Mapping[str, str | Path],
    path: str | Path,
    validation: Mapping[str, Sequence[tuple[int, float, float]]] | None = None,
) -> None:
    """Learning curves from `sos-bench train` CSV files: {label: csv path} -> success rate and
    mean episode reward against environment steps. validation: {label: [(steps, SR, SPL)]}
    (fractions) of checkpoints evaluated with `sos-bench evaluate`, drawn in a third panel."""
    import csv

    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    panels = 3 if validation else 2
    fig, axes = plt.subplots(1, panels, figsize=(5 * panels, 3.8))
    ax_sr, ax_rew = axes[0], axes[1]
    for k, (label, csv_path) in enumerate(runs.items()):
        with open(csv_path, newline="") as fh:
            rows = list(csv.DictReader(fh))
        steps = [int(r["timesteps"]) for r in rows]
        colour = TRAJECTORY_COLOURS[k % len(TRAJECTORY_COLOURS)]
        ax_sr.plot(steps, [100 * float(r["success_rate"]) for r in rows], color=colour, label=label)
        ax_rew.plot(
            steps, [float(r["episode_reward_mean"]) for r in rows], color=colour, label=label
        )
        if validation and label in validation:
            points = sorted(validation[label])
            axes[2].plot(
                [p[0] for p in points],
                [p[2] for p in points],
                "o-",
                color=colour,
                label=f"{label} SPL",
            )
            axes[2].plot(
                [p[0] for p in points],
                [p[1] for p in points],
                "s--",
                color=colour,
                alpha=0.6,
                label=f"{label} SR",
            )
    ax_sr.set_xlabel("environment steps")
    ax_sr.set_ylabel("training success rate (%, last 200 episodes)")
    ax_rew.set_xlabel("environment steps")
    ax_rew.set_ylabel("mean episode reward (last 200)")
    if validation:
        axes[2].set_xlabel("environment steps (checkpoint)")
        axes[2].set_ylabel("validation SR and SPL (NC&NS)")
        axes[2].set_ylim(0, 1)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
