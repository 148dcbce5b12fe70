"""The pinhole depth camera, rendered by Embree ray casting, batched over many poses.

Frame (docs/spec.md): world z-up, a pose is (x, y, yaw) with yaw counter-clockwise from +x. The
camera sits at floor_height + camera_height, looks along yaw, level (no pitch or roll). Pixels
are square; the focal length in pixels is (W / 2) / tan(hfov / 2). Pixel (row r, column c) looks
through the image point x = (c + 0.5 - W/2) / f (to the right), y = (H/2 - r - 0.5) / f (up):
row 0 is the top, column 0 the left. Depth is z-depth (distance along the optical axis), clipped
to [0, max_depth]; a ray that hits nothing reads max_depth.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .raycast import RayCaster
from .scenes.scene import Scene
from .spec import DEFAULT_SPEC, Spec

_MAX_RAYS_PER_CALL = 1 << 20


def image_plane(width: int, height: int, hfov_deg: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(x [W], y [H], focal length in pixels) of the pixel centres on the plane at unit depth."""
    focal = (width / 2.0) / np.tan(np.radians(hfov_deg) / 2.0)
    x = (np.arange(width) + 0.5 - width / 2.0) / focal
    y = (height / 2.0 - np.arange(height) - 0.5) / focal
    return x, y, float(focal)


class DepthCamera:
    """Renders z-depth images of one scene at a fixed resolution.

    ``render(poses)`` takes float [N, 3] poses (x, y, yaw) and returns float32 [N, H, W].
    """

    def __init__(
        self,
        scene: Scene,
        spec: Spec = DEFAULT_SPEC,
        *,
        width: int | None = None,
        height: int | None = None,
        caster: RayCaster | None = None,
    ) -> None:
        self.spec = spec
        self.width = int(width if width is not None else spec.image_width)
        self.height = int(height if height is not None else spec.image_height)
        if self.width < 1 or self.height < 1:
            raise ValueError(f"image size must be >= 1 x 1, got {self.width} x {self.height}")
        self.eye_z = float(scene.floor_height + spec.camera_height)
        self.caster = caster if caster is not None else RayCaster.from_scene(scene)
        x, y, self.focal = image_plane(self.width, self.height, spec.hfov_deg)
        xx, yy = np.meshgrid(x, y)  # [H, W]
        self._x = xx.ravel().astype(np.float32)
        self._y = yy.ravel().astype(np.float32)

    def directions(self, yaw: npt.ArrayLike) -> np.ndarray:
        """float32 [N, H*W, 3]: ray directions (forward component 1) for the given yaws."""
        yaw = np.asarray(yaw, dtype=np.float64).reshape(-1, 1)
        c, s = np.cos(yaw).astype(np.float32), np.sin(yaw).astype(np.float32)
        d = np.empty((len(yaw), self._x.size, 3), dtype=np.float32)
        d[:, :, 0] = c + self._x * s
        d[:, :, 1] = s - self._x * c
        d[:, :, 2] = self._y
        return d

    def render(self, poses: npt.ArrayLike) -> np.ndarray:
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        n, pixels = len(poses), self._x.size
        out = np.empty((n, pixels), dtype=np.float32)
        per_call = max(1, _MAX_RAYS_PER_CALL // pixels)
        max_depth = np.float32(self.spec.max_depth)
        for start in range(0, n, per_call):
            chunk = poses[start : start + per_call]
            d = self.directions(chunk[:, 2]).reshape(-1, 3)
            o = np.empty_like(d)
            o[:, 0] = np.repeat(chunk[:, 0].astype(np.float32), pixels)
            o[:, 1] = np.repeat(chunk[:, 1].astype(np.float32), pixels)
            o[:, 2] = np.float32(self.eye_z)
            t = self.caster.depth_along(o, d)
            np.minimum(t, max_depth, out=t)
            out[start : start + len(chunk)] = t.reshape(len(chunk), pixels)
        return out.reshape(n, self.height, self.width)

    def project(
        self, poses: npt.ArrayLike, points: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Project world points [N, 3] seen from poses [N, 3].

        Returns (row float [N], col float [N], z-depth [N]); row/col are continuous pixel
        coordinates (pixel (r, c) covers [r, r+1) x [c, c+1)); z-depth <= 0 is behind the camera.
        """
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        fwd, right, up = camera_coordinates(poses, points, self.eye_z)
        with np.errstate(divide="ignore", invalid="ignore"):
            col = self.width / 2.0 + self.focal * right / fwd
            row = self.height / 2.0 - self.focal * up / fwd
        return row, col, fwd


def pixel_depths(
    caster: RayCaster,
    eye_z: float,
    spec: Spec,
    poses: npt.ArrayLike,
    rows: npt.ArrayLike,
    cols: npt.ArrayLike,
    *,
    width: int | None = None,
    height: int | None = None,
) -> np.ndarray:
    """float32 [N, K]: the depth of pixels (rows [N, K], cols [N, K], ints inside the image) of
    the width x height image (default: spec's reference image) seen from poses [N, 3]: the same
    rays and the same numbers, bit for bit, as those pixels of ``DepthCamera.render``, without
    rendering the other pixels."""
    width = int(width if width is not None else spec.image_width)
    height = int(height if height is not None else spec.image_height)
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    rows = np.asarray(rows, dtype=np.int64).reshape(len(poses), -1)
    cols = np.asarray(cols, dtype=np.int64).reshape(len(poses), -1)
    if rows.size == 0:
        return np.zeros(rows.shape, dtype=np.float32)
    x, y, _ = image_plane(width, height, spec.hfov_deg)
    px, py = x.astype(np.float32)[cols], y.astype(np.float32)[rows]  # as render's meshgrid
    yaw = poses[:, 2].reshape(-1, 1)
    c, s = np.cos(yaw).astype(np.float32), np.sin(yaw).astype(np.float32)
    d = np.empty((*rows.shape, 3), dtype=np.float32)
    d[..., 0] = c + px * s
    d[..., 1] = s - px * c
    d[..., 2] = py
    o = np.empty_like(d)
    o[..., 0] = poses[:, 0].astype(np.float32)[:, None]
    o[..., 1] = poses[:, 1].astype(np.float32)[:, None]
    o[..., 2] = np.float32(eye_z)
    t = caster.depth_along(o.reshape(-1, 3), d.reshape(-1, 3))
    np.minimum(t, np.float32(spec.max_depth), out=t)
    return t.reshape(rows.shape)


def camera_coordinates(
    poses: np.ndarray, points: np.ndarray, eye_z: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(forward, right, up) coordinates [N] of world points [N, 3] in the camera frames of poses
    [N, 3]."""
    dx = points[:, 0] - poses[:, 0]
    dy = points[:, 1] - poses[:, 1]
    dz = points[:, 2] - eye_z
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    return c * dx + s * dy, s * dx - c * dy, dz
