"""Depth frames along a trajectory, re-rendered with the scene's DepthCamera, and the moment the
target became visible (``seen_at``: the run's own verdict). For a tour episode the ringed target
of each frame is the one the observation's single-target keys held there (``frame_targets``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from ..context import SceneContext

if TYPE_CHECKING:
    from ..episodes.schema import Episode
    from ..episodes.tour_schema import TourEpisode

__all__ = [
    "SPRITE_COLUMNS",
    "TrajectoryFrames",
    "display_depth",
    "frame_targets",
    "render_frames",
    "save_sprite",
    "seen_at",
    "sprite_image",
]

#: Frames per row of a sprite sheet (keeps sheets well under browsers' image size limits).
SPRITE_COLUMNS = 20


@dataclass(frozen=True)
class TrajectoryFrames:
    """``depth`` float32 [K, H, W] seen from each pose; ``target_pixel`` float [K, 2] (row, col)
    where the target projects into the image, NaN where it does not (behind or outside the
    view)."""

    depth: np.ndarray
    target_pixel: np.ndarray
    max_depth: float


def seen_at(row: dict, poses: npt.ArrayLike) -> int | None:
    """The index of the pose from which the target was seen in a results ``row`` whose
    trajectory is ``poses``, or None. The simulator ends an episode at the first pose that sees
    the target by the run's rule (its ``--visibility``, and for a surface target the reading
    range and viewing angle), so a success's last pose is that moment and a failure has none;
    the report never judges visibility again with another rule."""
    return len(np.asarray(poses)) - 1 if row.get("success") else None


def frame_targets(episode: Episode | TourEpisode, row: dict, poses: npt.ArrayLike) -> np.ndarray:
    """float64 [N, 3]: per pose [N, 3] of a run, the target its observation's single-target keys
    held: T of a single-target episode; of a tour, the unseen target nearest in floor-plane
    distance (``observation.nearest_unseen``), a target counting as seen from the step of the
    row's ``first_seen_steps`` on (every target once all are seen)."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    from ..episodes.tour_schema import TourEpisode
    from ..observation import nearest_unseen

    if not isinstance(episode, TourEpisode):
        single = np.asarray(episode.target_position, dtype=np.float64)
        return np.repeat(single.reshape(1, 3), len(poses), axis=0)
    targets = np.asarray(episode.target_positions, dtype=np.float64)
    first = np.asarray(row.get("first_seen_steps") or [-1] * len(targets), dtype=np.int64)
    out = np.empty((len(poses), 3))
    for i, pose in enumerate(poses):
        seen = (first >= 0) & (first <= i)
        out[i] = targets[nearest_unseen(pose[:2], targets, seen)]
    return out


def render_frames(
    context: SceneContext,
    poses: npt.ArrayLike,
    target: npt.ArrayLike,
    *,
    height: int = 64,
    width: int = 64,
) -> TrajectoryFrames:
    """Render the depth image of every pose [K, 3] of a trajectory in the scene of ``context``;
    ``target``: the target [3] to locate in every frame, or one per pose [K, 3]."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    target = np.broadcast_to(np.asarray(target, dtype=np.float64).reshape(-1, 3), poses.shape)
    camera = context.camera(height, width)
    depth = camera.render(poses)
    row, col, fwd = camera.project(poses, target)
    inside = (fwd > 0) & (row >= 0) & (row < height) & (col >= 0) & (col < width)
    pixel = np.where(inside[:, None], np.column_stack([row, col]), np.nan)
    return TrajectoryFrames(depth, pixel, float(context.spec.max_depth))


def display_depth(depth: np.ndarray, max_depth: float) -> np.ndarray:
    """Brightness in [0, 1] of depth images as the player and the videos show them:
    sqrt(depth / max_depth), so rooms a few metres deep are not all dark; max_depth white."""
    return np.sqrt(np.clip(np.asarray(depth, dtype=np.float64) / max_depth, 0.0, 1.0))


def sprite_image(frames: TrajectoryFrames) -> np.ndarray:
    """uint8 [rows * H, columns * W]: the frames (``display_depth``) as a sheet, left to right
    then top to bottom; unused tiles are black."""
    k, h, w = frames.depth.shape
    cols = min(k, SPRITE_COLUMNS)
    rows = math.ceil(k / cols)
    tiles = np.zeros((rows * cols, h, w), dtype=np.uint8)
    scaled = display_depth(frames.depth, frames.max_depth)
    tiles[:k] = (scaled * 255).round().astype(np.uint8)
    return tiles.reshape(rows, cols, h, w).transpose(0, 2, 1, 3).reshape(rows * h, cols * w)


def save_sprite(frames: TrajectoryFrames, path: Path) -> None:
    """Write the sheet of ``sprite_image`` as a greyscale PNG (atomically)."""
    from PIL import Image

    from ..io_utils import atomic_path

    with atomic_path(path) as tmp:
        Image.fromarray(sprite_image(frames), mode="L").save(tmp, format="PNG", optimize=True)
