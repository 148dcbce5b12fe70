"""One episode ready to draw: its scene context (grid, ray caster, cameras) and its goal set G
(for a tour episode, one G_k per target).

The one home of the pipeline behind ``sos-bench show``, the demo's episode picture, the report's
episode pages and the videos: episode file -> episode and metadata -> the scene it was
generated on -> grid and caster -> the cells that see the target.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..context import SceneContext
from ..episodes.schema import Episode, EpisodeSetMetadata
from ..episodes.tour_schema import TourEpisode
from ..errors import SosBenchError, did_you_mean
from ..results import TrajectoryOverlay

__all__ = [
    "EpisodeView",
    "episode_view",
    "load_episode_view",
    "load_scene_context",
    "save_view_picture",
]


@dataclass(frozen=True)
class EpisodeView:
    """An episode, the metadata of its set, its scene's context and G (bool [H, W]); for a
    tour episode G_1..G_K (bool [K, H, W])."""

    episode: Episode | TourEpisode
    metadata: EpisodeSetMetadata
    context: SceneContext
    goal_set: np.ndarray

    @property
    def title(self) -> str:
        ep = self.episode
        if isinstance(ep, TourEpisode):
            return (
                f"{ep.episode_id}: {ep.target_count} targets, shortest tour "
                f"{ep.tour_length:.2f} m, greedy tour {ep.greedy_length:.2f} m"
            )
        return (
            f"{ep.episode_id}: inspection {ep.inspection_path_length:.2f} m, navigation "
            f"until visible {ep.navigation_visible_length:.2f} m"
        )


def load_scene_context(
    metadata: EpisodeSetMetadata,
    scene_id: str,
    *,
    scenes_dir: str | None = None,
    episodes_path: str | Path | None = None,
) -> SceneContext:
    """The SceneContext of one scene of an episode set (the scene checked by its sha256;
    ``episodes_path``, the set's file or folder, is one of the scene roots)."""
    from ..episodes.resolve import load_episode_scene

    scene = load_episode_scene(
        metadata, scene_id, scenes_dir=scenes_dir, episodes_path=episodes_path
    )
    return SceneContext.from_scene(scene, metadata.spec)


def episode_view(
    episode: Episode | TourEpisode, metadata: EpisodeSetMetadata, context: SceneContext
) -> EpisodeView:
    """The view of an episode in the context of its scene (computes G, or each G_k)."""
    from ..visibility import candidate_set

    if isinstance(episode, TourEpisode):
        sets = [
            candidate_set(context.grid, context.caster, t, metadata.spec, normal=n)
            for t, n in zip(episode.target_positions, episode.target_surface_normals, strict=True)
        ]
        return EpisodeView(episode, metadata, context, np.stack(sets))
    goal_set = candidate_set(
        context.grid,
        context.caster,
        episode.target_position,
        metadata.spec,
        normal=episode.surface_normal,
    )
    return EpisodeView(episode, metadata, context, goal_set)


def load_episode_view(
    episodes_file: str | Path, episode_id: str, *, scenes_dir: str | None = None
) -> EpisodeView:
    """Read the episode ``episode_id`` of an episode file and build its view.

    Raises:
        SosBenchError: no such episode (with the closest id), or the scene cannot be loaded.
    """
    from ..episodes import read_episodes

    episodes, metadata = read_episodes(episodes_file)
    by_id = {e.episode_id: e for e in episodes}
    if episode_id not in by_id:
        raise SosBenchError(
            f"{episodes_file}: no episode {episode_id!r}."
            + (
                did_you_mean(episode_id, by_id)
                or (f" Its ids look like {next(iter(by_id))!r}." if by_id else "")
            )
        )
    episode = by_id[episode_id]
    context = load_scene_context(
        metadata, episode.scene_id, scenes_dir=scenes_dir, episodes_path=episodes_file
    )
    return episode_view(episode, metadata, context)


def save_view_picture(
    view: EpisodeView,
    path: Path,
    *,
    overlays: Sequence[TrajectoryOverlay] = (),
    title: str | None = None,
) -> None:
    """The episode picture (the paper's Fig. 3; Fig. 4 with overlays) written to ``path``; for
    a tour episode every target, its G_k, the shortest tour and where each overlay first saw
    each target (its row's ``first_seen_steps``)."""
    from ..plots import save_episode_picture

    seen_steps = None
    if isinstance(view.episode, TourEpisode):
        seen_steps = {o.label: tuple(o.row.get("first_seen_steps") or ()) for o in overlays}
    save_episode_picture(
        view.context.grid,
        view.episode,
        view.goal_set,
        path,
        trajectories={o.label: o.poses[:, :2] for o in overlays},
        title=title,
        seen_steps=seen_steps,
    )
