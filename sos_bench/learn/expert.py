"""The DAgger expert: NavigationOracle's action from any pose of a point-goal episode.

The expert (``ReplanningExpert``) is NavigationOracle (sos_bench.baselines.oracles) from the
current state: the oracle follows a stored shortest path, which the student leaves, so the
expert gives the oracle the path from the current pose to the next vertex of a shortest path
to the target: among the corner vertices known for the episode (those of its navigation path
and of every path replanned since) and the goal, the one seen from the pose (free segment)
with the least straight-line distance plus geodesic distance to the goal (the env's distance
field); when none is seen, a new shortest path (sos_bench.geodesics.shortest_path, about 50 ms)
from the pose. Two tolerances make the labels learnable: a heading error within
``heading_tolerance`` is a forward move rather than a turn (the oracle turns for any error
above 1e-9 rad, which a regressed action never hits, so the student would turn by tiny angles
forever) and a vertex within ``waypoint_reach`` counts as reached. With both 0 (1e-6 m) the
expert's action on the oracle's own trajectory is the oracle's (tests/test_dagger.py).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from ..baselines.oracles import NavigationOracle
from ..errors import SosBenchError
from ..freespace import segments_are_free
from ..geodesics import shortest_path
from ..policies import PrivilegedInfo
from ..sim import PHI_MAX, S_MAX

if TYPE_CHECKING:
    from ..grid import Grid

ORACLE_REACH = 1e-6
"""m: the oracle's own reach (NavigationOracle.reach)."""


class ReplanningExpert:
    """NavigationOracle's action from any pose of one point-goal episode (module docstring).

    grid: the navigable grid; episode: the Episode (its navigation path and target); field: the
    geodesic distance (m) of every cell to the navigation goal (SosEnv.target_distance_field)."""

    def __init__(
        self,
        grid: Grid,
        episode: Any,
        field: np.ndarray,
        *,
        heading_tolerance: float = 0.0,
        waypoint_reach: float = ORACLE_REACH,
    ) -> None:
        self.grid, self.episode, self.field = grid, episode, field
        self.heading_tolerance = float(heading_tolerance)
        self.reach = max(float(waypoint_reach), ORACLE_REACH)
        path = np.asarray(episode.navigation_path, dtype=np.float64).reshape(-1, 2)
        self.goal = path[-1].copy()
        self.vertices = path[1:-1].copy()
        """Corner vertices known for the episode (the goal apart)."""
        self.replans = 0
        self.oracle = NavigationOracle()

    def _field_at(self, points: np.ndarray) -> np.ndarray:
        rows, cols = self.grid.world_to_cell(points)
        h, w = self.field.shape
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        values = np.full(len(points), np.inf)
        values[inside] = self.field[rows[inside], cols[inside]]
        return values

    def waypoint(self, xy: np.ndarray) -> np.ndarray:
        """The next vertex of a shortest path from xy to the goal: the known vertex seen from xy
        with the least distance plus field value, or, when that one is within reach, the same
        among those nearer the goal that it sees; else a new shortest path's first vertex."""
        candidates = np.vstack([self.vertices, self.goal[None]])
        field = self._field_at(candidates)
        dist = np.hypot(*(candidates - xy).T)
        cost = dist + field
        seen = self._seen(xy, candidates, np.isfinite(field))
        if seen.any():
            k = int(np.argmin(np.where(seen, cost, np.inf)))
            if dist[k] > self.reach or k == len(candidates) - 1:
                return candidates[k]
            ahead = self._seen(candidates[k], candidates, field < field[k])
            if ahead.any():
                return candidates[int(np.argmin(np.where(ahead, cost, np.inf)))]
        self.replans += 1
        try:
            path = shortest_path(self.grid, xy, self.goal)
        except SosBenchError:  # the pose on a cell border (a slide's end): head for the goal
            path = None
        if path is None:
            return self.goal
        ahead = path.points[1:]
        far = np.hypot(*(ahead - xy).T) > self.reach
        far[-1] = True
        ahead = ahead[int(np.argmax(far)) :]
        self.vertices = np.vstack([ahead[:-1], self.vertices])
        return ahead[0].copy()

    def _seen(self, xy: np.ndarray, points: np.ndarray, which: np.ndarray) -> np.ndarray:
        """bool [N]: ``which`` and the segment xy -> points[k] is free."""
        out = np.asarray(which, dtype=bool).copy()
        idx = np.flatnonzero(out)
        if len(idx):
            out[idx] = segments_are_free(self.grid, np.broadcast_to(xy, (len(idx), 2)), points[idx])
        return out

    def act(self, pose: np.ndarray) -> np.ndarray:
        """float64 [3]: the oracle's action at ``pose`` (x, y, yaw) toward ``waypoint``."""
        pose = np.asarray(pose, dtype=np.float64).reshape(3)
        xy = pose[:2].copy()
        waypoint = self.waypoint(xy)
        episode = dataclasses.replace(self.episode, navigation_path=np.stack([xy, waypoint]))
        self.oracle.reset(seed=0)
        action = np.asarray(
            self.oracle.act(
                {"privileged": PrivilegedInfo(pose=pose.copy(), episode=episode, grid=self.grid)}
            ),
            dtype=np.float64,
        )
        distance = float(np.hypot(*(waypoint - xy)))
        if (
            action[0] > 0.5
            and abs(action[2]) * PHI_MAX <= self.heading_tolerance
            and distance > self.reach
        ):
            action = np.array([0.0, min(distance, S_MAX) / S_MAX, 0.0])
        return action
