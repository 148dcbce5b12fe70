"""Obstacle avoider, inspired by habitat's Goal Follower: turn toward the target, go forward when
the centre of the depth image is clear, turn away (to the more open side) otherwise.
Uses only the public observation (depth, target angle, step)."""

import math

import numpy as np

S_MAX = 0.35
PHI_MAX = math.pi / 4


CAMERA_HEIGHT = 1.25  # m, docs/spec.md
HFOV = math.pi / 2


def floor_depth(h: int, w: int) -> np.ndarray:
    """float [h]: the z-depth at which each image row meets an empty floor (inf above the horizon)."""
    focal = (w / 2) / math.tan(HFOV / 2)
    y = (h / 2 - np.arange(h) - 0.5) / focal
    with np.errstate(divide="ignore"):
        return np.where(y < 0, CAMERA_HEIGHT / -y, np.inf)


class ObstacleAvoider:
    name = "Obstacle Avoider"
    depth_resolution = (64, 64)

    def __init__(self, clearance: float = 0.45, aim_tolerance_deg: float = 10.0,
                 escape_steps: int = 3):
        self.clearance = float(clearance)
        self.aim_tolerance = math.radians(aim_tolerance_deg)
        self.escape_steps = int(escape_steps)

    def reset(self, *, seed: int) -> None:
        self._escaping = 0
        self._last_depth = None

    def act(self, obs) -> np.ndarray:
        depth = np.asarray(obs["depth"])
        h, w = depth.shape
        # pixels from camera height down that are nearer than the empty floor would be: obstacles
        band = depth[int(0.4 * h):]
        obstacle = band < 0.95 * floor_depth(h, w)[int(0.4 * h):, None]
        middle = np.where(obstacle, band, np.inf)[:, w // 4: 3 * w // 4]
        ahead = float(middle.min())
        # a forward step that left the image unchanged ran into something out of view
        last, self._last_depth = self._last_depth, depth.copy()
        moved_forward = obs["prev_actions"][0, 0] <= 0.5 and obs["prev_actions"][0, 1] > 0
        stuck = moved_forward and last is not None and np.abs(depth - last).max() < 1e-4
        clear = ahead > self.clearance and not stuck
        angle = float(obs["target_angle"])
        if self._escaping and clear:
            self._escaping -= 1
            return np.array([0.0, min(1.0, (ahead - self.clearance) / S_MAX), 0.0])
        if abs(angle) > self.aim_tolerance and not self._escaping:
            return np.array([1.0, 0.0, float(np.clip(angle / PHI_MAX, -1, 1))])
        if clear:
            self._escaping = 0
            return np.array([0.0, min(1.0, (ahead - self.clearance) / S_MAX), 0.0])
        open_depth = np.where(obstacle, band, 10.0)
        left, right = open_depth[:, : w // 2].mean(), open_depth[:, w // 2:].mean()
        self._escaping = self.escape_steps
        return np.array([1.0, 0.0, 1.0 if left >= right else -1.0])
