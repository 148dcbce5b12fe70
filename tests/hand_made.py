"""A hand-made single-target episode for simulator tests on analytic scenes: a start, a yaw and
a target, with placeholder ground truth (the start as goal and path; the tests that use it
check what the simulator does, not the ground truth)."""

from __future__ import annotations

import numpy as np

from sos_bench.episodes import Episode


def hand_made_episode(
    start_xy,
    yaw,
    target,
    *,
    scene_id="empty-room",
    episode_id=None,
    visible_cell_count=0,
    euclidean_distance=None,
    target_kind="point",
    target_normal=(0.0, 0.0, 0.0),
) -> Episode:
    """The episode ``{scene_id}:0000`` (or ``episode_id``) from ``start_xy`` facing ``yaw`` to
    ``target`` [3]; euclidean_distance defaults to the floor-plane distance S - T."""
    x, y = (float(v) for v in start_xy)
    if euclidean_distance is None:
        euclidean_distance = float(np.hypot(target[0] - x, target[1] - y))
    return Episode(
        episode_id=f"{scene_id}:0000" if episode_id is None else episode_id,
        scene_id=scene_id,
        split="test",
        start_position=[x, y, 0.0],
        start_yaw=yaw,
        target_position=target,
        euclidean_distance=euclidean_distance,
        geodesic_distance=1.0,
        geodesic_ratio=1.0,
        inspection_goal=[x, y, 0.0],
        inspection_path=[[x, y]],
        inspection_path_length=0.0,
        navigation_path=[[x, y]],
        navigation_path_length=0.0,
        navigation_visible_length=0.0,
        visible_cell_count=visible_cell_count,
        seed=0,
        target_kind=target_kind,
        target_normal=target_normal,
    )
