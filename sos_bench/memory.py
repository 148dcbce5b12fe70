"""What a policy can remember of its episode from its own observations: its pose (odometry) and
an egocentric map of what it has seen and where it has been.

Odometry. A landmark fixed in the world gives, by its body-frame vector, the robot's pose in
the frame of its start pose exactly: the rotations are its own turns, read from
``prev_actions`` (a turn always happens; under actuation noise the commanded one is used), and
the translation, slides and collision stops included, follows from the landmark's vector
(``landmark_vector``: the target of a single-target episode; on a tour, target 0 of the
episode, its slot of ``targets_vector``, since the single-target keys then hold the nearest
unseen target, which changes each time one is seen). The current target (``target_vector``) is
then placed in the start frame from the pose.

Map. Three grids in the start frame, ``WORLD_CELL`` m cells, ``WORLD_SIDE`` m a side centred on
the start: ``occupied`` (a depth pixel's point within the band that blocks the robot and within
sensor range plus 1 m), ``visits`` (how many observations the robot made from the cell) and
``bumps`` (the cells just ahead of the robot after a forward move that the odometry shows was
cut short: an obstacle it ran into, which the camera may never have shown, since the lowest
ray meets the floor 1.25 m ahead). Each observation gives ``EgocentricMemory.update(obs)``,
float32 [C, N, N]: the grids binned onto N x N cells of ``VIEW_SIDE`` m a side around the robot
in its body frame (row 0 ahead, the last row behind; column 0 left, the last right; the robot
between the middle rows and columns): channel 0 is 1 where a remembered obstacle lies in the
cell, channel 1 the visits of the cell, capped at ``VISIT_CAP`` and divided by it, channel 2
(C = 3, ``MEMORY_CHANNELS``) 1 where a bump lies in the cell. C = 2 is the first layout,
without bumps, which networks trained before the bump channel read.

Nothing here reads the simulator: the same observations give the same memory in training
(sos_bench.learn.envs) and in evaluation (sos_bench.baselines.learned).
"""

from __future__ import annotations

import math

import numpy as np

from .camera import image_plane
from .sim import commanded_motion
from .spec import DEFAULT_SPEC, Spec

__all__ = [
    "FIRST_MEMORY_CHANNELS",
    "MEMORY_CELLS",
    "MEMORY_CHANNELS",
    "MEMORY_KEY",
    "EgocentricMemory",
    "Odometry",
    "landmark_vector",
]

MEMORY_KEY = "memory"
"""The key of the memory in the Gymnasium observation (``SosEnv(memory_cells=N)``) and in the
observations a learned policy with memory feeds its network."""

MEMORY_CELLS = 24
"""N: cells of the egocentric view a side (the networks' default)."""
VIEW_SIDE = 6.0
"""m: side of the egocentric view (0.25 m cells at N = 24)."""
WORLD_CELL = 0.1
WORLD_SIDE = 48.0
"""m: the start-frame grids reach 24 m from the start (100 steps of 0.35 m go at most 35 m)."""
VISIT_CAP = 4
MEMORY_CHANNELS = 3
"""C of the memory [C, N, N]: obstacles, visits, bumps."""
FIRST_MEMORY_CHANNELS = 2
"""C of the first layout (obstacles, visits; no bumps), which networks and checkpoints saved
before the bump channel read."""
CHANNEL_CHOICES = (FIRST_MEMORY_CHANNELS, MEMORY_CHANNELS)
BUMP_SHARE = 0.5
"""A forward move that advances less than this share of the commanded step was cut short."""
BUMP_MIN_STEP = 0.05
"""m: commanded steps shorter than this mark no bump (too short to tell)."""
BUMP_DEPTHS = (0.05, 0.15, 0.25)
"""m beyond the robot's radius along its heading: the points a bump marks (the obstacle's
face and what lies behind it, into the view cell ahead of the robot's own)."""


TOUR_VECTORS = "targets_vector"
"""The key of the tour slots' body-frame vectors (one of ``observation.TOUR_KEYS``): slot k is
target k of the episode, fixed in the world."""


def landmark_vector(obs: dict) -> np.ndarray:
    """float64 [2]: the body-frame vector (x forward, y left) of the observation's landmark, a
    floor point fixed in the world all episode, from which ``Odometry`` reads the pose: slot 0
    of ``targets_vector`` (target 0) where the observation has the tour slots, else
    ``target_vector`` (the single target). On a tour ``target_vector`` holds the nearest unseen
    target, which switches when one is seen, so it is no landmark there."""
    if TOUR_VECTORS in obs:
        return np.asarray(obs[TOUR_VECTORS], dtype=np.float64)[0]
    return np.asarray(obs["target_vector"], dtype=np.float64)


def _rotated(c: float, s: float, vec: np.ndarray) -> np.ndarray:
    """The body-frame vector ``vec`` [2] in the start frame of a robot with cos, sin of yaw."""
    return np.array([c * vec[0] - s * vec[1], s * vec[0] + c * vec[1]])


class Odometry:
    """The robot's pose (x, y, yaw) in the frame of its start pose, from the observations, and
    the current target in that frame (module docstring)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.yaw = 0.0
        self.landmark: np.ndarray | None = None
        """The landmark (``landmark_vector``) in the start frame (from the first observation
        on)."""
        self.target: np.ndarray | None = None
        """The current target (``target_vector``) in the start frame (from the first observation
        on): the landmark itself on a single-target episode, on a tour the nearest unseen one."""
        self.pose = np.zeros(2)

    def update(self, obs: dict) -> None:
        """Advance by one observation (the harness's or the Gymnasium form)."""
        prev = np.asarray(obs["prev_actions"], dtype=np.float64)[0]
        if int(np.ravel(obs["step"])[0]) > 0:
            _, turn = commanded_motion(prev)
            self.yaw = math.remainder(self.yaw + turn, math.tau)
        vec = landmark_vector(obs)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        if self.landmark is None:
            self.landmark = vec.copy()
        self.pose = self.landmark - _rotated(c, s, vec)
        if TOUR_VECTORS in obs:
            current = np.asarray(obs["target_vector"], dtype=np.float64)
            self.target = self.pose + _rotated(c, s, current)
        else:
            self.target = self.landmark


class EgocentricMemory:
    """One episode's map (module docstring). ``reset()`` at the start of an episode, then
    ``update(obs)`` with every observation, the first included."""

    def __init__(
        self, cells: int = MEMORY_CELLS, spec: Spec = DEFAULT_SPEC, channels: int = MEMORY_CHANNELS
    ) -> None:
        if cells < 2 or cells % 2:
            raise ValueError(f"the memory's cells must be an even number >= 2, got {cells}")
        if channels not in CHANNEL_CHOICES:
            raise ValueError(
                f"the memory's channels must be one of {CHANNEL_CHOICES}, got {channels!r}"
            )
        self.cells = int(cells)
        self.channels = int(channels)
        self.spec = spec
        self.size = round(WORLD_SIDE / WORLD_CELL)
        self.band = (spec.max_climb / 2, spec.agent_height + 0.05)
        self.bump_reach = spec.agent_radius + np.array(BUMP_DEPTHS)
        """m ahead of the robot's centre: the points a bump marks."""
        self.odometry = Odometry()
        self._rays: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        self.reset()

    def reset(self) -> None:
        self.odometry.reset()
        self.occupied = np.zeros((self.size, self.size), dtype=bool)
        self.visits = np.zeros((self.size, self.size), dtype=np.int16)
        self.bumps = np.zeros((self.size, self.size), dtype=bool)

    def rays(self, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """(right [W], up [H]): image-plane coordinates per unit z-depth (sos_bench.camera)."""
        if shape not in self._rays:
            h, w = shape
            right, up, _ = image_plane(w, h, self.spec.hfov_deg)
            self._rays[shape] = (right, up)
        return self._rays[shape]

    def world_cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of start-frame points [K, 2] in the grids, the points outside dropped."""
        ij = np.floor(np.asarray(xy) / WORLD_CELL).astype(np.int64) + self.size // 2
        inside = np.all((ij >= 0) & (ij < self.size), axis=1)
        return ij[inside, 1], ij[inside, 0]

    def update(self, obs: dict) -> np.ndarray:
        """float32 [C, N, N]: the memory after this observation (module docstring)."""
        odo = self.odometry
        before, yaw_before = odo.pose.copy(), odo.yaw
        odo.update(obs)
        if self.channels == 3:
            self.mark_bump(obs, before, yaw_before)
        depth = np.asarray(obs["depth"], dtype=np.float64)
        right, up = self.rays(depth.shape)
        spec = self.spec
        hit = (depth > 0) & (depth < spec.max_depth - 1e-3)
        left = -right[None, :] * depth
        height = spec.camera_height + up[:, None] * depth
        low, high = self.band
        near = hit & (np.hypot(depth, left) < spec.sensor_range + 1.0)
        obstacle = near & (height > low) & (height < high)
        c, s = math.cos(odo.yaw), math.sin(odo.yaw)
        fwd, lft = depth[obstacle], left[obstacle]
        points = np.column_stack([odo.pose[0] + c * fwd - s * lft, odo.pose[1] + s * fwd + c * lft])
        rows, cols = self.world_cells(points)
        self.occupied[rows, cols] = True
        rows, cols = self.world_cells(odo.pose[None])
        self.visits[rows, cols] += 1
        return self.view()

    def mark_bump(self, obs: dict, before: np.ndarray, yaw_before: float) -> None:
        """Mark the cell ahead of the robot if the move that led to ``obs`` was a forward move
        cut short (advanced less than BUMP_SHARE of the commanded step along the heading)."""
        if int(np.ravel(obs["step"])[0]) == 0:
            return
        commanded, _ = commanded_motion(np.asarray(obs["prev_actions"], dtype=np.float64)[0])
        if commanded < BUMP_MIN_STEP:  # a turn, or a step too short to tell
            return
        heading = np.array([math.cos(yaw_before), math.sin(yaw_before)])
        if float((self.odometry.pose - before) @ heading) >= BUMP_SHARE * commanded:
            return
        rows, cols = self.world_cells(self.odometry.pose + self.bump_reach[:, None] * heading)
        self.bumps[rows, cols] = True

    def view(self) -> np.ndarray:
        """float32 [C, N, N]: the grids around the current pose in the body frame."""
        odo = self.odometry
        n = self.cells
        out = np.zeros((self.channels, n, n), dtype=np.float32)
        reach = VIEW_SIDE / math.sqrt(2)
        centre = self.size // 2
        lo = np.floor((odo.pose - reach) / WORLD_CELL).astype(int) + centre
        hi = np.floor((odo.pose + reach) / WORLD_CELL).astype(int) + centre + 1
        lo, hi = np.clip(lo, 0, self.size), np.clip(hi, 0, self.size)
        window = (slice(lo[1], hi[1]), slice(lo[0], hi[0]))
        c, s = math.cos(odo.yaw), math.sin(odo.yaw)
        cell = VIEW_SIDE / n
        grids = (self.occupied, self.visits, self.bumps)[: self.channels]
        for channel, grid in enumerate(g[window] for g in grids):
            rows, cols = np.nonzero(grid)
            if not len(rows):
                continue
            x = (cols + lo[0] - self.size // 2 + 0.5) * WORLD_CELL - odo.pose[0]
            y = (rows + lo[1] - self.size // 2 + 0.5) * WORLD_CELL - odo.pose[1]
            forward = c * x + s * y
            left = -s * x + c * y
            r = np.floor((VIEW_SIDE / 2 - forward) / cell).astype(np.int64)
            k = np.floor((VIEW_SIDE / 2 - left) / cell).astype(np.int64)
            inside = (r >= 0) & (r < n) & (k >= 0) & (k < n)
            if channel != 1:
                out[channel, r[inside], k[inside]] = 1.0
            else:
                np.add.at(out[1], (r[inside], k[inside]), grid[rows[inside], cols[inside]])
        np.minimum(out[1], VISIT_CAP, out=out[1])
        out[1] /= VISIT_CAP
        return out
