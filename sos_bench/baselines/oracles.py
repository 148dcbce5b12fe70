"""Oracles: privileged policies that follow a ground-truth path of the episode.

- NavigationOracle follows the shortest navigation path to the target (the paper's "navigation"
  behaviour); the episode ends as soon as the target becomes visible.
- InspectionOracle follows the shortest inspection path, then turns toward the target. It must
  score SR >= 99 % and SPL >= 0.95 in every mode: the check that generator, simulator and
  visibility agree.

Both use obs["privileged"] (pose, episode, grid), as any privileged plugin may.
"""

import math

import numpy as np

S_MAX = 0.35
PHI_MAX = math.pi / 4


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class _PathFollower:
    privileged = True
    reach = 1e-6  # m: a waypoint closer than this is reached

    def reset(self, *, seed: int) -> None:
        self._k = 1

    def _path(self, episode):
        raise NotImplementedError

    def act(self, obs) -> np.ndarray:
        info = obs["privileged"]
        x, y, yaw = (float(v) for v in info.pose)
        path = np.asarray(self._path(info.episode), dtype=float)
        while (
            self._k < len(path)
            and math.hypot(path[self._k, 0] - x, path[self._k, 1] - y) <= self.reach
        ):
            self._k += 1
        if self._k >= len(path):
            t = info.episode.target_position
            err = _wrap(math.atan2(t[1] - y, t[0] - x) - yaw)
            return np.array([1.0, 0.0, float(np.clip(err / PHI_MAX, -1, 1))])
        wx, wy = path[self._k]
        err = _wrap(math.atan2(wy - y, wx - x) - yaw)
        if abs(err) > 1e-9:
            return np.array([1.0, 0.0, float(np.clip(err / PHI_MAX, -1, 1))])
        dist = math.hypot(wx - x, wy - y)
        return np.array([0.0, min(dist, S_MAX) / S_MAX, 0.0])


class InspectionOracle(_PathFollower):
    name = "Oracle (shortest inspection path)"

    def _path(self, episode):
        return episode.inspection_path


class NavigationOracle(_PathFollower):
    name = "Oracle (shortest navigation path)"

    def _path(self, episode):
        return episode.navigation_path
