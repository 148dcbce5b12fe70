"""Obstacle avoider, inspired by habitat's Goal Follower: turn toward the target, go forward
when the centre of the depth image is clear, turn away (to the more open side) otherwise.
Uses only the public observation (depth, target angle)."""

import math

import numpy as np

S_MAX = 0.35
PHI_MAX = math.pi / 4


class ObstacleAvoider:
    name = "Obstacle Avoider"
    depth_resolution = (64, 64)

    def __init__(self, clearance: float = 0.6, aim_tolerance_deg: float = 10.0):
        self.clearance = float(clearance)
        self.aim_tolerance = math.radians(aim_tolerance_deg)

    def reset(self, *, seed: int) -> None:
        pass

    def act(self, obs) -> np.ndarray:
        angle = float(obs["target_angle"])
        depth = np.asarray(obs["depth"])
        h, w = depth.shape
        centre = depth[h // 3: 2 * h // 3, w // 3: 2 * w // 3]
        free_ahead = float(centre.min())
        if abs(angle) > self.aim_tolerance:
            return np.array([1.0, 0.0, float(np.clip(angle / PHI_MAX, -1, 1))])
        if free_ahead > self.clearance:
            step = min(S_MAX, free_ahead - self.clearance + 0.05)
            return np.array([0.0, step / S_MAX, 0.0])
        band = depth[h // 3: 2 * h // 3]
        left, right = band[:, : w // 2].mean(), band[:, w // 2:].mean()
        return np.array([1.0, 0.0, 1.0 if left >= right else -1.0])
