"""The visibility rule of the paper (Sec. III-B) and the candidate goal set G.

A target T (world x, y, z) is observable from a pose (x, y, yaw) iff
  1. its projection falls inside the reference image (spec.image_width x spec.image_height,
     spec.hfov_deg, square pixels): forward > 0, |right| / forward <= tan(hfov/2) and
     |up| / forward <= tan(vfov/2), in the camera frame of docs/spec.md;
  2. 0 < ||T_xy - C_xy|| <= sensor_range (floor-plane distance, the paper's d_target and delta);
  3. the line of sight from the camera centre to T meets no geometry before T, except within
     the last los_tolerance metres (Embree occlusion query on the open segment).
The candidate set G (Alg. 1) holds every navigable cell whose centre satisfies 2, 3 and the
vertical part of 1 for the yaw that faces T (rotation in place is free, so the yaw is not a
constraint). The image-based form of the paper (depth at the projected pixel, optionally
averaged over a window as on the real robot) is ``observable_from_depth``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .camera import DepthCamera, camera_coordinates
from .grid import Grid
from .raycast import RayCaster
from .spec import DEFAULT_SPEC, Spec


def line_of_sight_clear(
    caster: RayCaster, eyes: np.ndarray, target: np.ndarray, spec: Spec = DEFAULT_SPEC
) -> np.ndarray:
    """bool [N]: the segment from each eye [N, 3] to the target [3] (or targets [N, 3]) is clear."""
    eyes = np.asarray(eyes, dtype=np.float64).reshape(-1, 3)
    target = np.broadcast_to(np.asarray(target, dtype=np.float64), eyes.shape)
    seg = target - eyes
    dist = np.linalg.norm(seg, axis=1)
    clear = dist <= spec.los_tolerance
    test = ~clear
    if test.any():
        tfar = 1.0 - spec.los_tolerance / dist[test]
        clear[test] = ~caster.occluded(eyes[test], seg[test], tfar)
    return clear


def observable(
    caster: RayCaster,
    poses: npt.ArrayLike,
    target: npt.ArrayLike,
    floor_height: float,
    spec: Spec = DEFAULT_SPEC,
) -> np.ndarray:
    """bool [N]: the target [3] (or one target per pose, [N, 3]) is observable from each pose
    [N, 3] (the rule above). Each pose's verdict is computed alone: the same bits whatever else
    is in the batch."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    targets = np.broadcast_to(np.asarray(target, dtype=np.float64).reshape(-1, 3), (len(poses), 3))
    eye_z = floor_height + spec.camera_height
    fwd, right, up = camera_coordinates(poses, targets, eye_z)
    d_floor = np.hypot(targets[:, 0] - poses[:, 0], targets[:, 1] - poses[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        in_view = (
            (fwd > 0)
            & (np.abs(right) <= spec.tan_half_hfov * fwd)
            & (np.abs(up) <= spec.tan_half_vfov * fwd)
        )
    ok = in_view & (d_floor > 0) & (d_floor <= spec.sensor_range)
    if ok.any():
        eyes = np.column_stack([poses[ok, :2], np.full(ok.sum(), eye_z)])
        ok[ok] = line_of_sight_clear(caster, eyes, targets[ok], spec)
    return ok


def observable_some_yaw(
    caster: RayCaster,
    points_xy: npt.ArrayLike,
    target: npt.ArrayLike,
    floor_height: float,
    spec: Spec = DEFAULT_SPEC,
) -> np.ndarray:
    """bool [N]: T [3] is observable from each floor point [N, 2] with the yaw that faces it
    (rotation in place is free): the rule above without its horizontal part; the rule of G."""
    target = np.asarray(target, dtype=np.float64).reshape(3)
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    d = np.hypot(target[0] - pts[:, 0], target[1] - pts[:, 1])
    eye_z = floor_height + spec.camera_height
    ok = (d > 0) & (d <= spec.sensor_range) & (np.abs(target[2] - eye_z) <= spec.tan_half_vfov * d)
    if ok.any():
        eyes = np.column_stack([pts[ok], np.full(ok.sum(), eye_z)])
        ok[ok] = line_of_sight_clear(caster, eyes, target, spec)
    return ok


def candidate_set(
    grid: Grid, caster: RayCaster, target: npt.ArrayLike, spec: Spec = DEFAULT_SPEC
) -> np.ndarray:
    """bool [H, W]: the navigable cells from which the target is observable with some yaw (G)."""
    target = np.asarray(target, dtype=np.float64).reshape(3)
    res = grid.resolution
    h, w = grid.shape
    r_cells = int(np.ceil(spec.sensor_range / res)) + 1
    (tr,), (tc,) = grid.world_to_cell(target[None, :2])
    r0, r1 = max(0, tr - r_cells), min(h, tr + r_cells + 1)
    c0, c1 = max(0, tc - r_cells), min(w, tc + r_cells + 1)
    mask = np.zeros((h, w), dtype=bool)
    if r0 >= r1 or c0 >= c1:
        return mask
    rows, cols = np.nonzero(grid.free[r0:r1, c0:c1])
    rows, cols = rows + r0, cols + c0
    seen = observable_some_yaw(
        caster, grid.cell_centers(rows, cols), target, grid.floor_height, spec
    )
    mask[rows[seen], cols[seen]] = True
    return mask


def observable_from_depth(
    depth: np.ndarray,
    camera: DepthCamera,
    pose: npt.ArrayLike,
    target: npt.ArrayLike,
    *,
    window: int = 1,
) -> bool:
    """The paper's image-based rule: T is observable iff it projects inside the image, its
    floor-plane distance is in (0, sensor_range], and the depth image at its pixel (the mean over
    a window x window patch clipped to the image, e.g. 5 as on the real robot) is at least T's own
    z-depth minus los_tolerance. ``depth`` is camera.render([pose])[0]."""
    spec = camera.spec
    pose = np.asarray(pose, dtype=np.float64).reshape(1, 3)
    target = np.asarray(target, dtype=np.float64).reshape(1, 3)
    rows, cols, fwds = camera.project(pose, target)
    row, col, fwd = float(rows[0]), float(cols[0]), float(fwds[0])
    d_floor = float(np.hypot(*(target[0, :2] - pose[0, :2])))
    if not (fwd > 0 and 0 < d_floor <= spec.sensor_range):
        return False
    if not (0 <= row < camera.height and 0 <= col < camera.width):
        return False
    r, c = int(row), int(col)
    half = window // 2
    patch = depth[max(0, r - half) : r + half + 1, max(0, c - half) : c + half + 1]
    return bool(patch.mean() >= fwd - spec.los_tolerance)
