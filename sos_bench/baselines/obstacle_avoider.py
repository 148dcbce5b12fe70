"""Obstacle avoider: a goal follower that never drives into what it has seen.

It uses only the public observation (depth, target vector, its own past actions) and the
public robot/camera constants (``sos_bench.spec.DEFAULT_SPEC``); no map, no privileged info.
The algorithm and the reasons for its parameters are in docs/obstacle-avoider.md. In short:

1. Odometry (sos_bench.memory.Odometry). A landmark fixed in the world (the target; on a tour,
   target 0 of the episode: sos_bench.memory.landmark_vector) gives, by its body-frame vector,
   the robot's pose in the frame of its start pose exactly (rotations are its own turns, read
   from ``prev_actions``; the translation, slides and collision stops included, follows from
   the landmark's vector). No collision signal is needed. The goal is the current target (the
   single-target keys: on a tour the nearest unseen one) placed in that frame from the pose.
2. Memory. Every depth pixel is back-projected; points in the height band that blocks the
   robot become occupied cells of a small occupancy map (0.05 m cells, 24 m a side, anchored
   at the start pose), points on the floor mark cells as seen. The map is never forgotten, so
   an obstacle that drops below the camera's view (the lowest ray meets the floor 1.25 m
   ahead) is still avoided.
3. Heading. A fast-marching distance field to the target over that map (occupied cells grown
   by the robot radius and a margin are walls; unseen cells are free but slower than seen
   floor) gives the direction to go; the robot turns toward it.
4. Safety. A forward step is shortened so that every point of its swept segment stays more
   than ``clearance`` (robot radius + margin) from every occupied cell; a step that cannot go
   at least ``min_step`` becomes a turn. A step that the odometry shows was cut short marks
   the cell in front as occupied (an obstacle it could not see).
"""

from __future__ import annotations

import math

import numpy as np
import skfmm
from scipy import ndimage

from sos_bench.memory import Odometry
from sos_bench.spec import DEFAULT_SPEC

S_MAX = 0.35  # m, forward step at u2 = 1 (docs/spec.md section 10)
PHI_MAX = math.pi / 4  # rad, turn at |u3| = 1
PLAN_BORDER = 4.0  # m: the distance field covers the robot and the target and this around


class ObstacleAvoider:
    name = "Obstacle Avoider"
    depth_resolution = (128, 128)

    def __init__(
        self,
        margin: float = 0.12,
        plan_margin: float = 0.2,
        cell: float = 0.05,
        map_size: float = 24.0,
        unseen_speed: float = 0.5,
        min_step: float = 0.05,
        aim_tolerance_deg: float = 5.0,
        scan_turns: int = 6,
        look_limit: int = 2,
    ):
        spec = DEFAULT_SPEC
        self.clearance = spec.agent_radius + float(margin)
        """Closest approach (m) of the robot's centre to a mapped obstacle cell."""
        self.plan_clearance = spec.agent_radius + float(plan_margin)
        """Occupied cells grown by this (m) are walls for the distance field."""
        self.cell = float(cell)
        self.size = 2 * round(float(map_size) / self.cell / 2)  # even: planned on 2 x 2 cells
        self.unseen_speed = float(unseen_speed)
        self.min_step = float(min_step)
        self.aim_tolerance = math.radians(aim_tolerance_deg)
        self.scan_turns = int(scan_turns)
        self.look_limit = int(look_limit)
        self.tan_half_hfov = spec.tan_half_hfov
        self.focal = focal = (self.depth_resolution[1] / 2) / spec.tan_half_hfov
        self.camera_height = spec.camera_height
        self.max_depth = spec.max_depth
        self.sensor_range = spec.sensor_range
        self.obstacle_band = (spec.max_climb / 2, spec.agent_height + 0.05)
        self.floor_band = 0.05
        h, w = self.depth_resolution
        self.ray_right = (np.arange(w) + 0.5 - w / 2) / focal  # X per unit z-depth
        self.ray_up = (h / 2 - np.arange(h) - 0.5) / focal  # Y per unit z-depth

    # -- episode state ----------------------------------------------------------------------
    def reset(self, *, seed: int) -> None:
        self.occupied = np.zeros((self.size, self.size), dtype=bool)
        self.seen = np.zeros((self.size, self.size), dtype=bool)
        self.viewed = np.zeros((self.size, self.size), dtype=bool)
        self.scan_direction = 0.0
        self.looks = 0  # turns made to look at the sides of a step, since the last move
        self.odometry = Odometry()
        # (position before, commanded translation vector)
        self.commanded: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def yaw(self) -> float:
        return self.odometry.yaw

    @property
    def pose(self) -> np.ndarray:
        """The robot's position in the start frame (odometry)."""
        return self.odometry.pose

    @property
    def target(self) -> np.ndarray | None:
        """The current target in the start frame (known from the first observation on; on a
        tour the nearest unseen one, sos_bench.memory.Odometry.target)."""
        return self.odometry.target

    def to_cell(self, xy: np.ndarray) -> np.ndarray:
        return np.floor(np.asarray(xy) / self.cell).astype(np.int64) + self.size // 2

    def cell_centre(self, ij: np.ndarray) -> np.ndarray:
        return (np.asarray(ij, dtype=np.float64) - self.size // 2 + 0.5) * self.cell

    def mark(self, grid: np.ndarray, xy: np.ndarray) -> None:
        ij = self.to_cell(xy)
        inside = np.all((ij >= 0) & (ij < self.size), axis=1)
        grid[ij[inside, 1], ij[inside, 0]] = True

    def target_xy(self) -> np.ndarray:
        """The target in the start frame (known from the first observation on)."""
        if self.target is None:
            raise RuntimeError("act() before the episode's first observation")
        return self.target

    # -- perception -------------------------------------------------------------------------
    def update_pose(self, obs) -> None:
        self.odometry.update(obs)
        if self.commanded is not None:
            before, translation = self.commanded
            moved = float(np.dot(self.pose - before, translation)) / max(
                float(np.linalg.norm(translation)), 1e-9
            )
            if moved < np.linalg.norm(translation) - 1e-3:
                # cut short by something it could not see: mark it just ahead
                heading = translation / np.linalg.norm(translation)
                side = np.array([-heading[1], heading[0]])
                ahead = self.pose + heading * (DEFAULT_SPEC.agent_radius + self.cell)
                self.mark(self.occupied, ahead + np.outer(np.linspace(-0.1, 0.1, 5), side))
            self.commanded = None

    def update_map(self, depth: np.ndarray) -> None:
        d = np.asarray(depth, dtype=np.float64)
        hit = (d < self.max_depth - 1e-3) & (d > 0)
        forward = d
        left = -self.ray_right[None, :] * d
        height = self.camera_height + self.ray_up[:, None] * d
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        x = self.pose[0] + c * forward - s * left
        y = self.pose[1] + s * forward + c * left
        near = hit & (np.hypot(forward, left) < self.sensor_range + 1.0)
        low, high = self.obstacle_band
        obstacle = near & (height > low) & (height < high)
        floor = near & (height < self.floor_band)
        self.mark(self.occupied, np.column_stack([x[obstacle], y[obstacle]]))
        self.mark(self.seen, np.column_stack([x[floor], y[floor]]))
        self.update_viewed(d)

    def update_viewed(self, depth: np.ndarray) -> None:
        """Mark the cells near the robot that lie in the view, in front of what the rows at
        the horizon see (nothing at least as tall as the camera stands there)."""
        h, w = depth.shape
        horizon = depth[h // 2 - 1 : h // 2 + 1].min(0)
        reach = S_MAX + self.clearance + 4 * self.cell
        lo = np.clip(self.to_cell(self.pose - reach), 0, self.size)
        hi = np.clip(self.to_cell(self.pose + reach) + 1, 0, self.size)
        cols, rows = np.meshgrid(np.arange(lo[0], hi[0]), np.arange(lo[1], hi[1]))
        centres = self.cell_centre(np.column_stack([cols.ravel(), rows.ravel()])) - self.pose
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        forward = c * centres[:, 0] + s * centres[:, 1]
        left = -s * centres[:, 0] + c * centres[:, 1]
        ahead = forward > 1e-6
        column = np.full(len(forward), -1)
        column[ahead] = np.floor(-left[ahead] / forward[ahead] * self.focal + w / 2).astype(int)
        inside = ahead & (column >= 0) & (column < w)
        inside[inside] &= forward[inside] < horizon[column[inside]]
        self.viewed[rows.ravel()[inside], cols.ravel()[inside]] = True

    # -- decision ---------------------------------------------------------------------------
    def free_run(self, heading: float, need_viewed: bool = False) -> float:
        """How far (m, up to S_MAX) the robot can go along ``heading`` keeping ``clearance``
        from every occupied cell (or, where it is already closer, only moving away); with
        ``need_viewed``, also only as far as every cell ahead within the robot radius plus a
        cell of its path has been in view."""
        return float(self.free_runs(np.array([heading]), need_viewed)[0])

    def free_runs(self, headings: np.ndarray, need_viewed: bool = False) -> np.ndarray:
        """``free_run`` of each of ``headings`` (float [A]), in one pass."""
        reach = S_MAX + self.clearance + 2 * self.cell
        lo = np.clip(self.to_cell(self.pose - reach), 0, self.size)
        hi = np.clip(self.to_cell(self.pose + reach) + 1, 0, self.size)
        ts = np.linspace(0.0, S_MAX, 15)
        directions = np.column_stack([np.cos(headings), np.sin(headings)])  # [A, 2]
        points = self.pose + ts[None, :, None] * directions[:, None, :]  # [A, T, 2]
        ok = np.ones(points.shape[:2], dtype=bool)
        rows, cols = np.nonzero(self.occupied[lo[1] : hi[1], lo[0] : hi[0]])
        if len(rows):
            centres = self.cell_centre(np.column_stack([cols + lo[0], rows + lo[1]]))
            dist = np.sqrt(((points[:, :, None, :] - centres) ** 2).sum(-1))  # [A, T, N]
            start = dist[0, 0]
            # within the clearance of a cell it may only move away from that cell (it can
            # start there, or have been put there by a slide)
            ok = ~((dist <= self.clearance) & (dist < start - 1e-9)).any(2)
            if start.min() <= self.clearance:
                # and, so close that the grid's cells matter, within 30 deg of straight away
                # from the nearest cells (a corner: from both walls)
                nearest = start <= start.min() + self.cell
                away = ((self.pose - centres[nearest]) / start[nearest, None]).sum(0)
                away /= max(float(np.linalg.norm(away)), 1e-9)
                ok[:, 1:] &= (directions @ away >= math.cos(math.radians(30)))[:, None]
        if need_viewed:
            rows, cols = np.nonzero(~self.viewed[lo[1] : hi[1], lo[0] : hi[0]])
            centres = self.cell_centre(np.column_stack([cols + lo[0], rows + lo[1]]))
            if len(centres):
                ahead = directions @ (centres - self.pose).T > 0  # [A, M]
                dist = np.sqrt(((points[:, 1:, None, :] - centres) ** 2).sum(-1))
                dist = np.where(ahead[:, None, :], dist, np.inf)
                ok[:, 1:] &= dist.min(2) > DEFAULT_SPEC.agent_radius + self.cell
        bad = ~ok
        first = bad.argmax(1)
        runs = np.where(first > 0, ts[np.maximum(first - 1, 0)], 0.0)
        return np.where(bad.any(1), runs, S_MAX)

    def unviewed_side(self, heading: float) -> float:
        """+1 when the cells not yet in view next to a step along ``heading`` lie more to its
        left, else -1."""
        reach = S_MAX + self.clearance
        lo = np.clip(self.to_cell(self.pose - reach), 0, self.size)
        hi = np.clip(self.to_cell(self.pose + reach) + 1, 0, self.size)
        rows, cols = np.nonzero(~self.viewed[lo[1] : hi[1], lo[0] : hi[0]])
        rel = self.cell_centre(np.column_stack([cols + lo[0], rows + lo[1]])) - self.pose
        forward = rel @ np.array([math.cos(heading), math.sin(heading)])
        left = rel @ np.array([-math.sin(heading), math.cos(heading)])
        near = (forward > 0) & (np.abs(left) < S_MAX)
        return 1.0 if left[near].sum() >= 0 else -1.0

    def distance_field(self) -> tuple[np.ndarray, float, int] | None:
        """(travel time to the target over the map on 2 x 2 cells, masked where blocked; that
        cell's side; 2), or None when no clearance leaves the robot a way out."""
        step = 2  # plan on 0.1 m cells
        cell = self.cell * step
        n = self.size // step
        occ = np.asarray(self.occupied.reshape(n, step, n, step).any((1, 3)))
        seen = np.asarray(self.seen.reshape(n, step, n, step).any((1, 3)))
        target = self.target_xy()
        # only a window around the robot and the target (4 m beyond both), for speed
        lo = np.floor((np.minimum(self.pose, target) - PLAN_BORDER) / cell).astype(int)
        hi = np.floor((np.maximum(self.pose, target) + PLAN_BORDER) / cell).astype(int)
        lo, hi = np.clip(lo + n // 2, 0, n), np.clip(hi + n // 2 + 1, 0, n)
        window = (slice(lo[1], hi[1]), slice(lo[0], hi[0]))
        occ, seen = occ[window], seen[window]
        to_obstacle = ndimage.distance_transform_edt(~occ) * cell
        gx, gy = np.meshgrid(
            (np.arange(lo[0], hi[0]) - n // 2 + 0.5) * cell,
            (np.arange(lo[1], hi[1]) - n // 2 + 0.5) * cell,
        )
        to_target = np.hypot(gx - target[0], gy - target[1])
        to_robot = np.hypot(gx - self.pose[0], gy - self.pose[1])
        ij = self.to_cell(self.pose) // step - lo
        # where the robot already is closer than a clearance, the cells as far from obstacles
        # as it is stay open, so that it can move along and away
        at_robot = to_obstacle[ij[1], ij[0]]
        for clearance in (self.plan_clearance, self.clearance, DEFAULT_SPEC.agent_radius):
            clearance = min(clearance, at_robot - 0.5 * cell)
            blocked = (to_obstacle <= clearance) & (to_target > 0.3) & (to_robot > 0.5 * cell)
            speed = np.where(seen, 1.0, self.unseen_speed)
            # prefer keeping away from obstacles
            speed = speed * np.clip(to_obstacle / (clearance + 0.3), 0.2, 1.0)
            phi = np.ma.MaskedArray(to_target - 0.15, mask=blocked)
            try:
                field = skfmm.travel_time(phi, speed, dx=cell)
            except ValueError:
                continue
            if not np.ma.is_masked(field[ij[1], ij[0]]):
                full = np.full((n, n), np.inf)
                full[window] = np.ma.filled(field, np.inf)
                return full, cell, step
        return None

    def act(self, obs) -> np.ndarray:
        self.update_pose(obs)
        self.update_map(obs["depth"])
        if obs["step"] < self.scan_turns:
            # born in an unknown place: look all around before the first move
            if obs["step"] == 0:
                self.scan_direction = 1.0 if obs["target_angle"] >= 0 else -1.0
            return np.array([1.0, 0.0, self.scan_direction])
        planned = self.distance_field()
        if planned is None:
            target = self.target_xy()
            desired = math.atan2(target[1] - self.pose[1], target[0] - self.pose[0])
        else:
            desired = self.downhill(*planned)
        error = math.remainder(desired - self.yaw, math.tau)
        if abs(error) > self.aim_tolerance:
            return np.array([1.0, 0.0, float(np.clip(error / PHI_MAX, -1.0, 1.0))])
        run = self.free_run(self.yaw)
        if run < self.min_step:
            return np.array([1.0, 0.0, 1.0 if error >= 0 else -1.0])
        viewed_run = self.free_run(self.yaw, need_viewed=True)
        if viewed_run < self.min_step and self.looks < self.look_limit:
            # part of the step's sides was never in view: look there first
            self.looks += 1
            return np.array([1.0, 0.0, self.unviewed_side(self.yaw)])
        if viewed_run >= self.min_step:
            run = viewed_run
        self.looks = 0
        heading = np.array([math.cos(self.yaw), math.sin(self.yaw)])
        self.commanded = (self.pose.copy(), heading * run)
        return np.array([0.0, run / S_MAX, 0.0])

    def downhill(self, field, cell: float, step: int) -> float:
        """The heading whose free run ends where the least travel time is left (72 headings;
        a heading the robot cannot advance along at least ``min_step`` is never chosen)."""
        angles = self.yaw + np.linspace(-math.pi, math.pi, 72, endpoint=False)
        runs = self.free_runs(angles)
        n = field.shape[0]
        points = self.pose + runs[:, None] * np.column_stack([np.cos(angles), np.sin(angles)])
        ij = np.floor(points / cell).astype(int) + n // 2
        inside = np.all((ij >= 0) & (ij < n), axis=1) & (runs >= self.min_step)
        values = np.full(len(angles), np.inf)
        values[inside] = np.ma.filled(field, np.inf)[ij[inside, 1], ij[inside, 0]]
        if not np.isfinite(values).any():
            if runs.max() >= self.min_step:  # no way known: the longest free run
                return float(angles[runs.argmax()])
            return self.yaw + PHI_MAX  # boxed in: look around
        # a small preference for the current heading avoids dithering
        turn = np.abs(np.remainder(angles - self.yaw + math.pi, math.tau) - math.pi)
        return float(angles[int(np.argmin(values + 0.02 * turn))])
