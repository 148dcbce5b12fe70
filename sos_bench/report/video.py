"""``sos-bench show --video``: an episode as a video, top-down view and depth image side by
side, the moment the target became visible marked (GIF via Pillow; MP4 via ffmpeg)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import OutputError

if TYPE_CHECKING:  # matplotlib and the scene context are imported only when a video is written
    from matplotlib.animation import AbstractMovieWriter
    from matplotlib.artist import Artist

    from .episode_view import EpisodeView, TrajectoryOverlay

__all__ = ["VIDEO_FPS", "VIDEO_SUFFIXES", "check_video_path", "write_episode_video"]

VIDEO_SUFFIXES = (".gif", ".mp4")
VIDEO_FPS = 5
#: Frames the last pose is held for, so that the end can be seen.
HOLD_FRAMES = 5
FFMPEG_HINT = (
    "writing .mp4 needs ffmpeg, which is not installed (Debian/Ubuntu: apt-get "
    "install ffmpeg); or write a .gif"
)


def check_video_path(path: str | Path) -> None:
    """Raise OutputError unless ``path`` is a video this machine can write (suffix, ffmpeg)."""
    _writer(Path(path), VIDEO_FPS)


def _writer(path: Path, fps: int) -> AbstractMovieWriter:
    from matplotlib import animation

    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise OutputError(f"{path}: a video must end in {' or '.join(VIDEO_SUFFIXES)}")
    if suffix == ".gif":
        return animation.PillowWriter(fps=fps)
    if not animation.FFMpegWriter.isAvailable():
        raise OutputError(FFMPEG_HINT)
    return animation.FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])


def write_episode_video(
    view: EpisodeView,
    overlays: Sequence[TrajectoryOverlay],
    path: str | Path,
    *,
    fps: int = VIDEO_FPS,
    depth_size: int | None = None,
) -> Path:
    """Write the run of ``overlays[0]`` (a ``TrajectoryOverlay``) in the episode ``view`` as a
    video at ``path`` (.gif or .mp4): left the episode picture with every overlay's trajectory
    and the agent moving, right its depth image (the spec's resolution unless ``depth_size``)
    with the target's pixel ringed; from the first pose that sees the target on, both panels
    say so and the top-down view marks where.

    Raises:
        OutputError: an unknown suffix, or .mp4 without ffmpeg (checked before any work).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib import animation

    from ..io_utils import atomic_path
    from ..plots import TRAJECTORY_COLOURS, draw_episode, new_top_down_axes
    from .frames import display_depth, frame_targets, render_frames, seen_at

    path = Path(path)
    writer = _writer(path, fps)
    if not overlays:
        raise OutputError("a video needs a trajectory (--results)")
    run = overlays[0]
    spec = view.metadata.spec
    size = depth_size or spec.image_width
    frames = render_frames(
        view.context,
        run.poses,
        frame_targets(view.episode, run.row, run.poses),
        height=size if depth_size else spec.image_height,
        width=size,
    )
    first = seen_at(run.row, run.poses)
    poses = run.poses

    fig = plt.figure(figsize=(11.0, 5.0), dpi=80)
    ax_top = fig.add_axes((0.04, 0.08, 0.52, 0.82))
    ax_depth = fig.add_axes((0.62, 0.14, 0.34, 0.70))
    new_top_down_axes(view.context.grid, ax=ax_top)
    draw_episode(
        ax_top,
        view.context.grid,
        view.episode,
        view.goal_set,
        trajectories={o.label: o.poses[:, :2] for o in overlays},
    )
    ax_top.legend(loc="upper left", fontsize=6, framealpha=0.85)
    fig.suptitle(f"{view.episode.episode_id}: {run.label}", fontsize=10)
    colour = TRAJECTORY_COLOURS[0]
    (agent,) = ax_top.plot([], [], "o", color=colour, mec="black", ms=10, zorder=5)
    (heading,) = ax_top.plot([], [], "-", color="black", lw=2, zorder=5)
    (seen_star,) = ax_top.plot([], [], "*", color="#ffd43b", mec="black", ms=18, zorder=6)
    shown = display_depth(frames.depth, frames.max_depth)
    image = ax_depth.imshow(shown[0], cmap="gray", vmin=0.0, vmax=1.0, interpolation="nearest")
    ax_depth.set_xticks([])
    ax_depth.set_yticks([])
    (ring,) = ax_depth.plot([], [], "o", mfc="none", mec="#ff3b3b", mew=2, ms=14)
    caption = ax_depth.set_title("", fontsize=10)
    count = len(poses)

    def draw(k: int) -> tuple[Artist, ...]:
        k = min(k, count - 1)
        x, y, yaw = poses[k]
        agent.set_data([x], [y])
        heading.set_data([x, x + 0.5 * np.cos(yaw)], [y, y + 0.5 * np.sin(yaw)])
        image.set_data(shown[k])
        r, c = frames.target_pixel[k]
        ring.set_data([c - 0.5] if np.isfinite(c) else [], [r - 0.5] if np.isfinite(r) else [])
        seen = first is not None and k >= first
        if seen:
            seen_star.set_data([poses[first, 0]], [poses[first, 1]])
        caption.set_text(
            f"depth, step {k} / {count - 1}" + (f"   TARGET VISIBLE (step {first})" if seen else "")
        )
        caption.set_color("#c92a2a" if seen else "black")
        ax_depth.patch.set_edgecolor("#c92a2a" if seen else "white")
        return agent, heading, image, ring, seen_star, caption

    anim = animation.FuncAnimation(fig, draw, frames=count + HOLD_FRAMES, blit=False)
    with atomic_path(path) as tmp:
        final = tmp.with_suffix(path.suffix)
        try:
            anim.save(str(final), writer=writer)
            final.replace(tmp)
        finally:
            final.unlink(missing_ok=True)
            plt.close(fig)
    return path
