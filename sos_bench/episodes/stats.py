"""Statistics of an episode set (what `sos-bench stats` prints): plain functions over episodes."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from ..plots import save_figure
from .schema import Episode
from .tour_schema import TourEpisode


def episode_statistics(episodes: Sequence[Episode]) -> dict:
    """Counts, means and the paper's comparison: the mean shortest inspection path length vs the
    mean length along the shortest navigation path until the target is visible
    (paper, Gibson: 2.1 m vs 2.45 m, ratio 0.857). Strict JSON: a ratio without a
    denominator (every navigation-until-visible length 0) is None, never NaN."""
    if not episodes:
        return {"episodes": 0, "scenes": 0}
    col = lambda name: np.array([getattr(e, name) for e in episodes], dtype=np.float64)  # noqa: E731
    insp, vis = col("inspection_path_length"), col("navigation_visible_length")
    return {
        "episodes": len(episodes),
        "scenes": len({e.scene_id for e in episodes}),
        "mean_euclidean_distance": float(col("euclidean_distance").mean()),
        "mean_geodesic_distance": float(col("geodesic_distance").mean()),
        "mean_geodesic_ratio": float(col("geodesic_ratio").mean()),
        "mean_inspection_path_length": float(insp.mean()),
        "mean_navigation_visible_length": float(vis.mean()),
        "inspection_to_navigation_visible_ratio": (
            float(insp.mean() / vis.mean()) if vis.mean() > 0 else None
        ),
        "share_inspection_shorter": float((insp < vis - 1e-9).mean()),
        "mean_visible_cell_count": float(col("visible_cell_count").mean()),
    }


HISTOGRAM_COLUMNS = {
    "euclidean_distance": "Euclidean distance S-T (m)",
    "geodesic_ratio": "geodesic / Euclidean",
    "inspection_path_length": "shortest inspection path (m)",
    "navigation_visible_length": "navigation path until visible (m)",
}


def text_histogram(values: npt.ArrayLike, bins: int = 10, width: int = 40) -> list[str]:
    counts, edges = np.histogram(np.asarray(values, dtype=np.float64), bins=bins)
    top = max(int(counts.max()), 1)
    return [
        f"  {lo:7.3f} - {hi:7.3f} | {'#' * round(width * c / top):<{width}} {c}"
        for lo, hi, c in zip(edges[:-1], edges[1:], counts, strict=True)
    ]


def _ratio(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.3f}"


def format_statistics(stats: dict, episodes: Sequence[Episode]) -> str:
    if not stats["episodes"]:
        return "no episodes"
    lines = [
        f"episodes                      {stats['episodes']} in {stats['scenes']} scene(s)",
        f"mean Euclidean distance       {stats['mean_euclidean_distance']:.3f} m",
        f"mean geodesic distance        {stats['mean_geodesic_distance']:.3f} m "
        f"(ratio {stats['mean_geodesic_ratio']:.3f})",
        f"mean shortest inspection path {stats['mean_inspection_path_length']:.3f} m",
        f"mean navigation until visible {stats['mean_navigation_visible_length']:.3f} m",
        f"inspection / navigation       {_ratio(stats['inspection_to_navigation_visible_ratio'])}"
        " (paper, Gibson: 2.10 / 2.45 = 0.857)",
        f"inspection strictly shorter   {100 * stats['share_inspection_shorter']:.1f} "
        "% of episodes",
    ]
    for name, label in HISTOGRAM_COLUMNS.items():
        lines.append(f"\n{label}")
        lines.extend(text_histogram([getattr(e, name) for e in episodes]))
    return "\n".join(lines)


def save_statistics_plot(episodes: Sequence[Episode], path: str | Path) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(9, 6.5))
    for ax, (name, label) in zip(axes.ravel(), HISTOGRAM_COLUMNS.items(), strict=True):
        ax.hist([getattr(e, name) for e in episodes], bins=20, color="#6a5acd", alpha=0.85)
        ax.set_xlabel(label)
        ax.set_ylabel("episodes")
    fig.tight_layout()
    save_figure(fig, path)


def tour_statistics(episodes: Sequence[TourEpisode]) -> dict:
    """Counts and means of a set of tour episodes, overall and per K: the shortest tour's length,
    the nearest-first and greedy tours against it (mean ratio, and the share where the
    nearest-first order is the tour's), the step budget. Strict JSON."""
    if not episodes:
        return {"episodes": 0, "scenes": 0, "by_target_count": {}}

    def summary(group: Sequence[TourEpisode]) -> dict:
        tour = np.array([e.tour_length for e in group])
        ratio = lambda name: float(  # noqa: E731
            np.mean([getattr(e, name) / e.tour_length if e.tour_length > 0 else 1.0 for e in group])
        )
        return {
            "episodes": len(group),
            "mean_tour_length": float(tour.mean()),
            "mean_nearest_first_to_tour": ratio("nearest_first_length"),
            "mean_greedy_to_tour": ratio("greedy_length"),
            # the stored tour is never longer than the nearest-first one (spec section 18), so
            # equal lengths mean the naive order is optimal; comparing the orders themselves
            # misses ties (two targets served by one goal, orders of equal length)
            "share_nearest_first_order_optimal": float(
                np.mean([e.nearest_first_length <= e.tour_length for e in group])
            ),
            "mean_max_steps": float(np.mean([e.max_steps for e in group])),
        }

    counts = sorted({e.target_count for e in episodes})
    return {
        "scenes": len({e.scene_id for e in episodes}),
        **summary(episodes),
        "by_target_count": {
            str(k): summary([e for e in episodes if e.target_count == k]) for k in counts
        },
    }


def format_tour_statistics(stats: dict) -> str:
    if not stats["episodes"]:
        return "no episodes"
    lines = [f"tour episodes {stats['episodes']} in {stats['scenes']} scene(s)"]
    lines.append(
        "K      episodes  tour (m)  nearest-first/tour  greedy/tour  NF order optimal  budget"
    )
    rows = [("all", stats), *stats["by_target_count"].items()]
    for k, s in rows:
        lines.append(
            f"{k:<6} {s['episodes']:>8}  {s['mean_tour_length']:8.2f}  "
            f"{s['mean_nearest_first_to_tour']:18.3f}  {s['mean_greedy_to_tour']:11.3f}  "
            f"{100 * s['share_nearest_first_order_optimal']:15.0f} %  {s['mean_max_steps']:6.0f}"
        )
    return "\n".join(lines)
