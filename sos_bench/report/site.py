"""``build_report``: results files -> a static site (``sos-bench report``).

Layout of the output folder::

    index.html                      the leaderboard of every episode set (tabs per mode)
    assets/report.css, report.js    shipped with the site (nothing is fetched)
    <set>/policy-<policy>.html      per policy: metrics, outcomes, per-scene table, worst episodes
    <set>/episodes.html             every episode with each policy's outcome and SPL
    <set>/episode-<id>.html         selected episodes (``model`` docstring for the rule)
    <set>/episode-<id>/top.png      its top-down picture; depth-<hash>.png its players' frames

Episode pages need the episode file: the first of ``episodes_files``, the results'
``episodes_file`` and the dataset's committed split whose sha256 is the set's.
"""

from __future__ import annotations

import contextlib
import hashlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from ..errors import SosBenchError, did_you_mean
from ..io_utils import atomic_write_text, check_output_path
from . import DEFAULT_FRAME_SIZE, DEFAULT_WORST
from .model import EpisodeSetEntry, group_results, select_episodes, slug
from .pages import episode_page, episodes_page, index_page, policy_page

if TYPE_CHECKING:  # the scene context (Embree, the grid) is imported only when pages need it
    from .episode_view import EpisodeView

__all__ = ["PLAYER_FPS", "ReportSite", "build_report", "find_episodes_file"]

PLAYER_FPS = 6.0
ASSETS = ("report.css", "report.js")


@dataclass(frozen=True)
class ReportSite:
    """What ``build_report`` wrote: the index page, the sets, the counts of pages."""

    out: Path
    index: Path
    sets: tuple
    episode_pages: int
    skipped_sets: tuple
    """Keys of the sets without episode pages (their episode file was not found)."""


def find_episodes_file(entry: EpisodeSetEntry, candidates: Sequence = ()) -> Path | None:
    """The first episode file whose ``episodes_sha256`` is the set's, among ``candidates``, the
    results' ``episodes_file`` and the committed file of their dataset split; None if none."""
    from ..datasets import load_recipe
    from ..episodes.io import episodes_sha256

    paths = [Path(c) for c in candidates]
    for policy in entry.policies:
        data = policy.data
        if data.get("episodes_file"):
            paths.append(Path(data["episodes_file"]))
        ds = data.get("dataset") or {}
        if ds.get("name") and ds.get("split"):
            with contextlib.suppress(SosBenchError):
                paths.append(load_recipe(ds["name"]).split(ds["split"]).committed_path)
    for path in dict.fromkeys(paths):
        if path.exists() and episodes_sha256(path) == entry.sha256:
            return path
    return None


def _write_assets(out: Path) -> None:
    folder = out / "assets"
    folder.mkdir(parents=True, exist_ok=True)
    static = resources.files("sos_bench.report") / "static"
    for name in ASSETS:
        atomic_write_text(folder / name, (static / name).read_text(encoding="utf-8"))


def _picture(
    view: EpisodeView, fit: Iterable[npt.ArrayLike], path: Path
) -> tuple[tuple[int, int], list[float]]:
    """Write the episode's top-down picture (no trajectories, its view fitted to ``fit``);
    returns its (width, height) in pixels and the affine world -> pixel map (ax, bx, ay, by):
    pixel x = ax * x + bx, pixel y = ay * y + by."""
    import matplotlib.pyplot as plt
    from PIL import Image

    from ..io_utils import atomic_path
    from ..plots import draw_episode, new_top_down_axes

    fig, ax = new_top_down_axes(view.context.grid, view.title)
    draw_episode(ax, view.context.grid, view.episode, view.goal_set, fit=fit)
    # the picture is the tight box (inches) at the figure's dpi: image pixel = display pixel
    # minus the box's corner, y downwards (no renderer given: the canvas's, as savefig uses)
    box = fig.get_tightbbox().padded(0.1)
    (x0, y0), (x1, y1) = ax.transData.transform([(0.0, 0.0), (1.0, 1.0)])
    left, top = box.x0 * fig.dpi, box.y1 * fig.dpi
    affine = [float(x1 - x0), float(x0 - left), float(-(y1 - y0)), float(top - y0)]
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=fig.dpi, format="png", bbox_inches=box)
        with Image.open(tmp) as img:
            width, height = img.size
    plt.close(fig)
    return (width, height), affine


def _episode_page(
    entry: EpisodeSetEntry,
    view: EpisodeView,
    trajectories: Mapping[str, Mapping[tuple[str, str], np.ndarray]],
    folder: Path,
    frame_size: int,
) -> str:
    from ..plots import TRAJECTORY_COLOURS
    from .frames import SPRITE_COLUMNS, frame_targets, render_frames, save_sprite, seen_at

    ep = view.episode
    name = slug(ep.episode_id)
    assets = folder / f"episode-{name}"
    assets.mkdir(parents=True, exist_ok=True)
    colours = {
        p.slug: TRAJECTORY_COLOURS[k % len(TRAJECTORY_COLOURS)]
        for k, p in enumerate(entry.policies)
    }
    runs: dict = {}
    sprites: dict = {}
    for mode in entry.modes:
        for policy in entry.policies:
            poses = trajectories[policy.slug].get((ep.episode_id, mode))
            row = next((r for r in policy.rows(mode) if r["episode_id"] == ep.episode_id), None)
            if poses is None or row is None:
                continue
            key = hashlib.sha256(np.ascontiguousarray(poses).tobytes()).hexdigest()[:16]
            if key not in sprites:
                frames = render_frames(
                    view.context,
                    poses,
                    frame_targets(ep, row, poses),
                    height=frame_size,
                    width=frame_size,
                )
                save_sprite(frames, assets / f"depth-{key}.png")
                sprites[key] = frames
            frames = sprites[key]
            runs.setdefault(mode, {})[policy.slug] = {
                "poses": np.round(poses, 3).tolist(),
                "outcome": row["outcome"],
                "sprite": f"episode-{name}/depth-{key}.png",
                "frames": len(poses),
                "columns": min(len(poses), SPRITE_COLUMNS),
                "visible": seen_at(row, poses),
                **(
                    {"first_seen": list(row["first_seen_steps"])}
                    if "first_seen_steps" in row
                    else {}
                ),
                "target_pixel": [
                    None if np.isnan(p).any() else np.round(p, 1).tolist()
                    for p in frames.target_pixel
                ],
            }
    fit = [np.asarray(r["poses"])[:, :2] for by in runs.values() for r in by.values()]
    size, affine = _picture(view, fit, assets / "top.png")
    return episode_page(
        entry,
        ep,
        picture=f"episode-{name}/top.png",
        picture_size=size,
        world_to_pixel=affine,
        runs=runs,
        colours=colours,
        frame_size=(frame_size, frame_size),
        fps=PLAYER_FPS,
    )


def build_report(
    results_paths: Sequence[str | Path],
    out: str | Path,
    *,
    episodes_files: Sequence[str | Path] = (),
    worst: int = DEFAULT_WORST,
    episode_ids: Sequence[str] = (),
    scenes_dir: str | None = None,
    frame_size: int = DEFAULT_FRAME_SIZE,
    log: Callable[[str], None] | None = None,
) -> ReportSite:
    """Write the site of ``results_paths`` into the folder ``out`` (module docstring).

    worst: episode pages for each policy's ``worst`` worst episodes in each mode; episode_ids:
    more episodes to give a page. log: called with one line per step (None: silent).

    Raises:
        SosBenchError: unreadable results, results of one set that cannot share a table, an
            episode id in no set, or a scene that cannot be loaded.
    """
    from ..episodes import read_episodes
    from .episode_view import episode_view, load_scene_context

    say = log or (lambda _line: None)
    out = Path(out)
    check_output_path(out, folder=True)
    sets = group_results(results_paths)
    all_ids = {str(r["episode_id"]) for e in sets for p in e.policies for r in p.results.rows}
    for eid in episode_ids:
        if eid not in all_ids:
            raise SosBenchError(
                f"--episode {eid!r}: no results row has this episode id."
                + did_you_mean(eid, all_ids)
            )
    out.mkdir(parents=True, exist_ok=True)
    _write_assets(out)
    skipped, count = [], 0
    for entry in sets:
        folder = out / entry.key
        folder.mkdir(parents=True, exist_ok=True)
        chosen = select_episodes(
            entry,
            worst,
            [
                e
                for e in episode_ids
                if e in {str(r["episode_id"]) for p in entry.policies for r in p.results.rows}
            ],
        )
        episodes_file = find_episodes_file(entry, episodes_files) if chosen else None
        pages: dict = {}
        if chosen and episodes_file is None:
            skipped.append(entry.key)
            say(
                f"{entry.key}: no episode file with sha256 {entry.sha256[:12]} found; pass "
                "--episodes FILE for episode pages"
            )
        elif chosen and episodes_file is not None:
            episodes, meta = read_episodes(episodes_file)
            by_id = {e.episode_id: e for e in episodes}
            trajectories = {
                p.slug: (p.results.trajectories() if p.has_trajectories else {})
                for p in entry.policies
            }
            by_scene: dict = {}
            for eid in chosen:
                if eid in by_id:
                    by_scene.setdefault(by_id[eid].scene_id, []).append(by_id[eid])
            for scene_id, scene_episodes in by_scene.items():
                context = load_scene_context(
                    meta, scene_id, scenes_dir=scenes_dir, episodes_path=episodes_file
                )
                for ep in scene_episodes:
                    html = _episode_page(
                        entry, episode_view(ep, meta, context), trajectories, folder, frame_size
                    )
                    page_name = f"episode-{slug(ep.episode_id)}.html"
                    atomic_write_text(folder / page_name, html)
                    pages[ep.episode_id] = page_name
                    count += 1
            say(f"{entry.key}: {len(pages)} episode page(s) from {episodes_file}")
        for policy in entry.policies:
            atomic_write_text(
                folder / f"policy-{policy.slug}.html", policy_page(entry, policy, pages, worst)
            )
        atomic_write_text(folder / "episodes.html", episodes_page(entry, pages))
    index = out / "index.html"
    atomic_write_text(index, index_page(sets))
    return ReportSite(
        out=out, index=index, sets=tuple(sets), episode_pages=count, skipped_sets=tuple(skipped)
    )
