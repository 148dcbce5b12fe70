"""Oracles: privileged policies that follow a ground-truth path of the episode.

- NavigationOracle follows the shortest navigation path to the target (the paper's "navigation"
  behaviour); the episode ends as soon as the target becomes visible.
- InspectionOracle follows the shortest inspection path, then turns toward the target. It must
  score SR >= 99 % and SPL >= 0.95 in every mode: the check that generator, simulator and
  visibility agree.

For tour episodes (several targets, docs/spec.md "Tour episodes"):

- TourOracle follows the shortest tour, turning at each of its goals toward the targets the goal
  serves. It must score SR 100 % and tour SPL 1.000 in every mode (the same check for tours).
- GreedyOracle follows the greedy tour (each leg the shortest path to the nearest unseen G_k):
  how much the order matters.

All use obs["privileged"] (pose, episode, grid), as any privileged plugin may; the tour oracles
also the harness's ``targets_seen`` slots.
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


# --------------------------------------------------------------------------------------------
# tours (episodes with several targets, docs/spec.md "Tour episodes")

_ALIGNED = 1e-9  # rad: a heading this close to the wanted one faces it
NUDGE = 1e-10
"""m: the step toward a faced target that stayed unseen. A goal is a cell centre, and a target
may lie exactly at the sensor range from it (targets and goals on the 0.05 m lattice: a
distance of 100 cells, or 28 x 96); the robot reaches the centre only to rounding (1e-15 m),
possibly just beyond the range, so it steps this far closer once and looks again (1e-10 m of
path: tour SPL 1 to 1e-9)."""


def _turn_toward(x: float, y: float, yaw: float, point) -> tuple[float, np.ndarray]:
    """(heading error, the action that turns toward ``point``) from the pose (x, y, yaw)."""
    err = _wrap(math.atan2(point[1] - y, point[0] - x) - yaw)
    return err, np.array([1.0, 0.0, float(np.clip(err / PHI_MAX, -1, 1))])


def _arc_lengths(path: np.ndarray) -> np.ndarray:
    """float64 [M]: the arc length of each vertex of a polyline [M, 2] from its first."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])


class _TourFollower:
    """Follows a polyline of a tour episode (``_path``) as ``_PathFollower`` does, and at its
    goal vertices turns in place toward the targets served there, one after the other, until
    the harness marks each seen (``obs["targets_seen"]``; a target faced and still unseen gets
    one ``NUDGE`` closer first). ``_stops`` says which vertices are
    goals and what to look at there: a tuple of targets (known), or None (probe: the unseen
    targets of ``_order`` in turn, stopping at the first that facing does not reveal). At the
    path's end it turns toward the nearest unseen target."""

    privileged = True
    name = "Oracle (a tour)"
    reach = _PathFollower.reach

    def reset(self, *, seed: int) -> None:
        self._k = 0  # the vertex to reach next (0: the start, where the robot is)
        self._stops: dict[int, tuple[int, ...] | None] | None = None
        self._looking: list[int] | None = None  # targets still to face at the current vertex
        self._probing = False
        self._nudged: set[tuple[int, int]] = set()  # (vertex, target) pairs nudged toward

    def _path(self, episode) -> np.ndarray:
        raise NotImplementedError

    def _order(self, episode) -> tuple[int, ...]:
        raise NotImplementedError

    def _goal_stops(self, episode, grid, path: np.ndarray) -> dict[int, tuple[int, ...] | None]:
        raise NotImplementedError

    def act(self, obs) -> np.ndarray:
        info = obs["privileged"]
        episode = info.episode
        if "targets_seen" not in obs:
            raise ValueError(f"{self.name} follows a tour: it runs on tour episodes only")
        x, y, yaw = (float(v) for v in info.pose)
        targets = np.asarray(episode.target_positions, dtype=float)
        seen = np.asarray(obs["targets_seen"], dtype=bool)[: len(targets)]
        path = np.asarray(self._path(episode), dtype=float)
        if self._stops is None:
            self._stops = self._goal_stops(episode, info.grid, path)
        while self._k < len(path) and math.hypot(*(path[self._k] - (x, y))) <= self.reach:
            if self._looking is None:
                stop = self._stops.get(self._k, ())
                self._probing = stop is None
                self._looking = list(self._order(episode) if stop is None else stop)
            while self._looking and seen[self._looking[0]]:
                self._looking.pop(0)
            if self._looking:
                err, turn = _turn_toward(x, y, yaw, targets[self._looking[0]])
                if abs(err) > _ALIGNED:
                    return turn
                if (self._k, self._looking[0]) not in self._nudged:
                    self._nudged.add((self._k, self._looking[0]))
                    return np.array([0.0, NUDGE / S_MAX, 0.0])
                # facing it, nudged, and not seen: a probe ends here (not served at this goal)
                if self._probing:
                    self._looking.clear()
                else:
                    self._looking.pop(0)
                continue
            self._k += 1
            self._looking = None
        if self._k >= len(path):
            unseen = np.flatnonzero(~seen)
            pick = unseen if unseen.size else np.arange(len(targets))
            d = np.hypot(targets[pick, 0] - x, targets[pick, 1] - y)
            return _turn_toward(x, y, yaw, targets[pick[int(np.argmin(d))]])[1]
        wx, wy = path[self._k]
        err, turn = _turn_toward(x, y, yaw, (wx, wy))
        if abs(err) > _ALIGNED:
            return turn
        return np.array([0.0, min(math.hypot(wx - x, wy - y), S_MAX) / S_MAX, 0.0])


def _vertex_of(path: np.ndarray, point: np.ndarray, after: int) -> int:
    """The index (>= after) of the vertex of ``path`` nearest ``point``."""
    d = np.hypot(*(path[after:] - point).T)
    return after + int(np.argmin(d))


class TourOracle(_TourFollower):
    """Follows the shortest tour (``tour_path``); at the vertex of each goal of ``tour_goals``
    it faces the targets that goal serves (those whose ``first_seen_lengths`` is the goal's
    arc length), in ``tour_order``. Must score SR 100 % and tour SPL 1.000 in every mode."""

    name = "Oracle (shortest tour)"

    def _path(self, episode) -> np.ndarray:
        return episode.tour_path

    def _order(self, episode) -> tuple[int, ...]:
        return tuple(episode.tour_order)

    def _goal_stops(self, episode, grid, path: np.ndarray) -> dict[int, tuple[int, ...] | None]:
        vertices, after = [], 0
        for goal in np.asarray(episode.tour_goals, dtype=float):
            after = _vertex_of(path, goal, after)
            vertices.append(after)
        arcs = _arc_lengths(path)[vertices]
        stops: dict[int, list[int]] = {}
        for t in episode.tour_order:
            at = vertices[int(np.argmin(np.abs(arcs - episode.first_seen_lengths[t])))]
            stops.setdefault(at, []).append(int(t))
        return {v: tuple(ts) for v, ts in stops.items()}


class GreedyOracle(_TourFollower):
    """Follows the greedy tour (``greedy_path``: each leg the shortest path to the nearest
    unseen G_k). Its goals are the vertices at cell centres (the other vertices of a path sit
    next to reflex corners: sos_bench.geodesics); at each it faces the unseen targets of
    ``greedy_order`` in turn until one stays unseen (the targets a goal serves come together
    in that order, the first of them the one its leg was for)."""

    name = "Oracle (greedy tour)"

    def _path(self, episode) -> np.ndarray:
        return episode.greedy_path

    def _order(self, episode) -> tuple[int, ...]:
        return tuple(episode.greedy_order)

    def _goal_stops(self, episode, grid, path: np.ndarray) -> dict[int, tuple[int, ...] | None]:
        cells = (path - np.asarray(grid.origin, dtype=float)) / grid.resolution
        centred = np.all(np.abs(cells - np.floor(cells) - 0.5) <= 1e-6, axis=1)
        centred[-1] = True  # the last goal, whatever rounding did
        return {int(v): None for v in np.flatnonzero(centred)}
