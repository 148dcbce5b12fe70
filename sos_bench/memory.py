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

``MemoryBatch`` holds the memories of several episodes (a batched policy's slots) and updates
them with one numpy call per operation over the batch, to the same arrays bit for bit.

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


def bump_heading(
    obs: dict, before: np.ndarray, yaw_before: float, pose: np.ndarray
) -> np.ndarray | None:
    """The start-frame heading [2] of the move that led to ``obs`` (from ``before``, yaw
    ``yaw_before`` to ``pose``) if it was a forward move cut short (advanced less than
    BUMP_SHARE of the commanded step along the heading), else None."""
    if int(np.ravel(obs["step"])[0]) == 0:
        return None
    commanded, _ = commanded_motion(np.asarray(obs["prev_actions"], dtype=np.float64)[0])
    if commanded < BUMP_MIN_STEP:  # a turn, or a step too short to tell
        return None
    heading = np.array([math.cos(yaw_before), math.sin(yaw_before)])
    if float((pose - before) @ heading) >= BUMP_SHARE * commanded:
        return None
    return heading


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
        cut short (``bump_heading``)."""
        heading = bump_heading(obs, before, yaw_before, self.odometry.pose)
        if heading is None:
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


VIEW_WINDOW = math.floor(2 * VIEW_SIDE / math.sqrt(2) / WORLD_CELL) + 3
"""World cells a side of the window ``MemoryBatch`` cuts around each pose: at least the
``hi - lo`` of ``EgocentricMemory.view`` (85 or 86 cells), the same for every row."""


class MemoryBatch:
    """The egocentric memories of several episodes, updated together: ``update(obs_list,
    slots)`` gives, for every observation, what ``EgocentricMemory.update`` gives for it in
    the memory of its slot (the same float32 arrays, bit for bit: tests/test_memory_batched.py),
    with one numpy call per operation over the batch. The grids of all slots are stacked
    ([slots, S, S]); each slot keeps its own ``Odometry``. ``reset(slot)`` at the start of the
    slot's episode."""

    def __init__(
        self,
        cells: int = MEMORY_CELLS,
        spec: Spec = DEFAULT_SPEC,
        channels: int = MEMORY_CHANNELS,
        slots: int = 1,
    ) -> None:
        """``slots``: how many slots to make room for at once (more grow the grids)."""
        self.single = EgocentricMemory(cells, spec, channels)
        """The layout (cells, channels, grid size, band, rays) and the reference update."""
        self.rows: dict[int, int] = {}
        """slot -> its row of the stacked grids (in the order slots first appear)."""
        self.odometry: list[Odometry] = []
        size = self.single.size
        self.occupied = np.zeros((0, size, size), dtype=bool)
        self.visits = np.zeros((0, size, size), dtype=np.int16)
        self.bumps = np.zeros((0, size, size), dtype=bool)
        self._windows: tuple[np.ndarray, ...] = ()
        self._grow(max(1, int(slots)))

    def _grow(self, rows: int) -> None:
        """``rows`` more rows of empty grids, and the views of their windows."""
        self.occupied, self.visits, self.bumps = (
            np.concatenate([grid, np.zeros((rows, *grid.shape[1:]), grid.dtype)])
            for grid in (self.occupied, self.visits, self.bumps)
        )
        # [rows, S - W + 1, S - W + 1, W, W]: window (y, x) of a row, without a copy
        self._windows = tuple(
            np.lib.stride_tricks.sliding_window_view(grid, (VIEW_WINDOW, VIEW_WINDOW), (1, 2))
            for grid in (self.occupied, self.visits, self.bumps)
        )

    def row_of(self, slot: int) -> int:
        """The row of ``slot`` in the stacked grids (a new slot gets empty grids)."""
        if slot not in self.rows:
            row = self.rows[slot] = len(self.odometry)
            self.odometry.append(Odometry())
            if row >= len(self.occupied):
                self._grow(len(self.occupied))  # double the rows: amortised copies
        return self.rows[slot]

    def reset(self, slot: int) -> None:
        row = self.row_of(slot)
        self.odometry[row].reset()
        self.occupied[row] = False
        self.visits[row] = 0
        self.bumps[row] = False

    def update(self, obs_list: list[dict], slots: list[int]) -> np.ndarray:
        """float32 [B, C, N, N]: the memory of each observation's slot after it (slots
        distinct)."""
        if len(set(slots)) != len(slots):
            raise ValueError(f"the slots of one memory update must be distinct, got {slots}")
        rows = np.array([self.row_of(s) for s in slots], dtype=np.int64)
        one = self.single
        pose = np.empty((len(rows), 2))
        cos_sin = np.empty((len(rows), 2))
        bumps: list[np.ndarray] = []
        for k, (obs, row) in enumerate(zip(obs_list, rows, strict=True)):
            odo = self.odometry[row]
            before, yaw_before = odo.pose.copy(), odo.yaw
            odo.update(obs)
            pose[k] = odo.pose
            cos_sin[k] = math.cos(odo.yaw), math.sin(odo.yaw)
            if one.channels == MEMORY_CHANNELS:
                heading = bump_heading(obs, before, yaw_before, odo.pose)
                if heading is not None:
                    points = odo.pose + one.bump_reach[:, None] * heading
                    bumps.append(np.column_stack([np.full(len(points), row), points]))
        if bumps:
            marked = np.concatenate(bumps)
            self._mark(self.bumps, marked[:, 0].astype(np.int64), marked[:, 1], marked[:, 2])
        self._map_obstacles(obs_list, rows, pose, cos_sin)
        flat, inside = self._cells(rows, pose[:, 0], pose[:, 1])
        np.add.at(self.visits.reshape(-1), flat[inside], 1)
        return self._view(rows, pose, cos_sin)

    def _cells(
        self, rows: np.ndarray, x: np.ndarray, y: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(flat [K], inside [K]): the flat indices into the stacked grids of start-frame
        points (x, y) of the rows ``rows``, and which lie in the grids (as world_cells)."""
        size = self.single.size
        col = np.floor(x / WORLD_CELL).astype(np.int64) + size // 2
        row = np.floor(y / WORLD_CELL).astype(np.int64) + size // 2
        inside = (col >= 0) & (col < size) & (row >= 0) & (row < size)
        return (rows * size + row) * size + col, inside

    def _mark(self, grid: np.ndarray, rows: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
        flat, inside = self._cells(rows, x, y)
        grid.reshape(-1)[flat[inside]] = True

    def _map_obstacles(
        self, obs_list: list[dict], rows: np.ndarray, pose: np.ndarray, cos_sin: np.ndarray
    ) -> None:
        """The depth pixels' obstacle points into ``occupied``: EgocentricMemory.update's
        points and cells, the same numbers, computed for fewer pixels. A pixel under one of
        the same depth in its image column is skipped when that one is in the height band:
        its point (a function of the column and the depth: a wall's pixels down a column) is
        that one's, obstacle or not. The sensor-range test ``hypot(depth, left) < range``
        is decided from the squares where they are clear of the limit (by 1e-9, far beyond
        their rounding) and by ``hypot`` elsewhere."""
        one = self.single
        spec = one.spec
        depth = np.stack([np.asarray(o["depth"], dtype=np.float64) for o in obs_list])
        right, up = one.rays(depth.shape[1:])
        low, high = one.band
        height = spec.camera_height + up[None, :, None] * depth
        banded = (depth > 0) & (depth < spec.max_depth - 1e-3) & (height > low) & (height < high)
        first = banded.copy()
        first[:, 1:] &= ~(banded[:, :-1] & (depth[:, 1:] == depth[:, :-1]))
        idx = np.flatnonzero(first)
        fwd = depth.reshape(-1)[idx]
        lft = -right[idx % depth.shape[2]] * fwd
        limit = spec.sensor_range + 1.0
        squares = fwd * fwd + lft * lft
        near = squares < limit * limit
        unsure = np.abs(squares - limit * limit) <= 1e-9 * limit * limit
        if unsure.any():
            near[unsure] = np.hypot(fwd[unsure], lft[unsure]) < limit
        k = idx[near] // (depth.shape[1] * depth.shape[2])
        fwd, lft = fwd[near], lft[near]
        c, s = cos_sin[k, 0], cos_sin[k, 1]
        x = pose[k, 0] + c * fwd - s * lft
        y = pose[k, 1] + s * fwd + c * lft
        self._mark(self.occupied, rows[k], x, y)

    def _view(self, rows: np.ndarray, pose: np.ndarray, cos_sin: np.ndarray) -> np.ndarray:
        """float32 [B, C, N, N]: each row's grids around its pose (EgocentricMemory.view),
        from one window of VIEW_WINDOW cells a side per row: it holds the view's window, and
        its other cells lie more than the view's half-diagonal from the pose (out of view)."""
        one = self.single
        n, size, b = one.cells, one.size, len(rows)
        out = np.zeros((b, one.channels, n, n), dtype=np.float32)
        reach = VIEW_SIDE / math.sqrt(2)
        centre = size // 2
        lo = np.floor((pose - reach) / WORLD_CELL).astype(int) + centre
        start = np.clip(lo, 0, size - VIEW_WINDOW)
        cell = VIEW_SIDE / n
        for channel, view in enumerate(self._windows[: one.channels]):
            windows = view[rows, start[:, 1], start[:, 0]]
            flat = np.flatnonzero(windows)
            if not len(flat):
                continue
            k, cell_of = np.divmod(flat, VIEW_WINDOW * VIEW_WINDOW)
            wr, wc = np.divmod(cell_of, VIEW_WINDOW)
            x = (wc + start[k, 0] - size // 2 + 0.5) * WORLD_CELL - pose[k, 0]
            y = (wr + start[k, 1] - size // 2 + 0.5) * WORLD_CELL - pose[k, 1]
            c, s = cos_sin[k, 0], cos_sin[k, 1]
            forward = c * x + s * y
            left = -s * x + c * y
            r = np.floor((VIEW_SIDE / 2 - forward) / cell).astype(np.int64)
            q = np.floor((VIEW_SIDE / 2 - left) / cell).astype(np.int64)
            inside = (r >= 0) & (r < n) & (q >= 0) & (q < n)
            if channel != 1:
                out[k[inside], channel, r[inside], q[inside]] = 1.0
            else:
                values = windows.reshape(-1)[flat[inside]]
                np.add.at(out[:, 1], (k[inside], r[inside], q[inside]), values)
        np.minimum(out[:, 1], VISIT_CAP, out=out[:, 1])
        out[:, 1] /= VISIT_CAP
        return out
