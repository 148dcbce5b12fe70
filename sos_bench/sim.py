"""The episode simulator: action space, dynamics, collisions, success and the observation.

Frames (docs/spec.md section 1)
    A pose is (x, y, yaw): world floor-plane position (m) and heading, counter-clockwise from +x
    (rad), kept wrapped to [-pi, pi). The body frame is x forward (along yaw), y left.

Actions (paper Sec. III-D)
    An action is u = (u1, u2, u3): any array-like holding exactly three finite numbers (shape
    (3,), (1, 3) or (3, 1) alike: it is read as ``np.asarray(u, float64).reshape(-1)``). Other
    sizes, non-numbers, NaN and +-inf are refused with ``PolicyError`` naming the policy, the
    episode id and the step (the ``step`` of the observation the action answers, 0-based).
    Values are then clipped to u1, u2 in [0, 1] and u3 in [-1, 1]. If u1 <= 0.5 the robot moves
    forward along its yaw by s = u2 * S_MAX (S_MAX = 0.35 m); if u1 > 0.5 it rotates in place by
    phi = u3 * PHI_MAX (PHI_MAX = pi / 4), the position unchanged. So u1 < 0 is a move, u2 = 2
    moves 0.35 m, u3 = -3 rotates by -pi / 4.

Collisions (paper Sec. IV, Table I)
    The robot is a point that must stay *inside the navigable grid* (docs/spec.md section 7:
    every cell whose closed square the point or segment touches is free; ``grid.free`` is the
    free space already eroded by the agent radius). A forward move is the segment from the
    position a to b = a + s (cos yaw, sin yaw); its *contact point* is its first point that
    touches a blocked cell, backed off along the segment by 1e-6 m so that the robot stays
    strictly inside (``sos_bench.freespace.first_contact``). Three modes (``Mode``):

    * ``cs`` (collisions with sliding, as habitat-sim's try_step): the robot moves to the
      contact point, then the rest of the step (b minus the contact point) is projected on the
      tangent of the blocked cell face it hit -- a face of constant x (``face_axis`` 0) keeps
      the y component, a face of constant y (``face_axis`` 1) the x component -- and that slide
      is collision-tested the same way (to its own contact point, no second slide). Hitting a
      concave corner (a face of each kind at once) stops the robot; hitting the convex corner of
      a blocked cell exactly (both cells beside the corner free) slides along the axis of the
      larger remaining component (equal within 1e-9 relative, e.g. a 45 degree hit: stop).
    * ``cns`` (collisions, no sliding): the robot stops at the contact point.
    * ``ncns`` (no collisions allowed): as ``cns``, and the collision ends the episode as a
      failure (outcome ``Outcome.COLLISION``, ``"collision"``).

    A step whose motion was cut short (the contact point is reached before b) counts one
    collision, whatever the slide then does. Rotations never collide.

Success, timeout, path length
    After ``reset`` and after each step the target T is tested with exactly the ground truth's
    rule, ``sos_bench.visibility.observable`` (docs/spec.md section 6), from the current pose
    with its current yaw. If T is observable the episode ends with outcome ``"success"``
    (possibly at step 0). An ``ncns`` collision ends it first with ``"collision"`` (the pose
    stays at the contact point). Otherwise after MAX_STEPS = 100 steps (``max_steps``) it ends
    with ``"timeout"``. The path length p is the sum of the translations actually performed
    (after collision handling, slides included); rotations add nothing.

Observation (``make_observation``, the same dict for the harness and the Gymnasium env)
    ``depth``         float32 [H, W]: z-depth image (m, clipped to [0, max_depth]) rendered by
                      ``DepthCamera.render`` from the pose, at the resolution asked for
                      (default 128 x 128);
    ``target_vector`` float64 [2]: T's floor-plane position in the body frame (x forward, y left);
    ``target_angle``  float: atan2(target_vector[1], target_vector[0]) in [-pi, pi) (the
                      paper's Delta theta: positive when T is to the left);
    ``prev_actions``  float64 [3, 3]: the last three *clipped* actions, newest first (row 0 is
                      the action of the previous step), zero rows before the first steps;
    ``step``          int: the number of steps taken so far;
    ``target_normal`` float64 [3] (``EpisodeSim.observation`` only, not ``make_observation``):
                      n_T of a surface target in the body frame (x forward, y left, z up), zero
                      for a point target (docs/spec.md section 16).
    An ``EpisodeSim`` built with ``render_depth=False`` (the harness, for a policy that never
    reads the depth image: ``LoadedPolicy.reads_depth``) renders nothing and its observations
    have no ``depth``; everything else, the depth noise's own stream aside (unused), is the
    same, as is every step's outcome.

Tours (several targets, ``TourEpisode``; docs/spec.md section 11)
    The simulator holds a target set (positions [K, 3], normals [K, 3], surface flags [K]) and a
    seen mask; an ``Episode`` is a set of one, by the same code. Each settle (after ``reset``
    and after each step that did not end in an ``ncns`` collision) tests every unseen target
    with the visibility rule from the pose; a target that passes is *seen* (for good; its step
    is its first-seen step, targets seen at one step in index order). The episode is a success
    when every target is seen; ``ncns`` collisions and the timeout as above, the budget of a
    tour being its own ``max_steps``. ``target_vector``, ``target_angle`` and ``target_normal``
    hold the *current* target: the unseen target nearest in floor-plane straight-line distance
    to the observation's (estimated) position, ties to the smaller index (every target when all
    are seen; for a single target the target itself). A tour's observation also holds the slot
    arrays ``observation.TOUR_FIELDS``.

Surface targets
    For a surface target (``episode.target_kind == "surface"``) the success test is the
    visibility rule with the surface conditions (``surface.reading_conditions``), the same code
    as its ground truth.

Conditions (``sos_bench.conditions.Conditions``, docs/spec.md section 15)
    ``visibility`` picks the success test's rule (``visibility.VISIBILITY_RULES``; geometric by
    default). ``depth_noise`` corrupts the observation's depth image and ``actuation_noise``
    makes the executed motion differ from the commanded one, with ``target_vector`` and
    ``target_angle`` then read from a drifting odometry estimate (``sos_bench.noise``). The
    success test, collisions, path length and ``pose`` stay those of the true pose. The noise
    is drawn from generators spawned from ``noise_seed`` and restarted by every reset.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .camera import DepthCamera
from .conditions import DEFAULT_CONDITIONS, Conditions
from .context import SceneContext
from .errors import PolicyError
from .freespace import first_contact_face, segment_is_free
from .grid import Grid
from .modes import Mode, Outcome
from .noise import NoiseStreams, Odometry
from .observation import KEYS as OBSERVATION_KEYS
from .observation import (
    TARGET_NORMAL,
    body_frame_angle,
    body_frame_normal,
    body_frame_vector,
    nearest_unseen,
    tour_slots,
)

if TYPE_CHECKING:
    from .episodes.schema import Episode
    from .episodes.tour_schema import TourEpisode

__all__ = [
    "MAX_STEPS",
    "PHI_MAX",
    "S_MAX",
    "CollisionMode",
    "EpisodeSim",
    "Mode",
    "MotionResult",
    "Outcome",
    "SceneContext",
    "TargetSet",
    "apply_motion",
    "clip_action",
    "commanded_motion",
    "make_observation",
    "observation_from_depth",
    "wrap_angle",
]

S_MAX = 0.35
"""m: the largest forward translation of one step (paper: s_max)."""
PHI_MAX = math.pi / 4.0
"""rad: the largest rotation of one step (paper: phi_max)."""
MAX_STEPS = 100
"""Steps per episode before a timeout (paper: 100)."""

_TWO_PI = 2.0 * math.pi
_CORNER_TIE = 1e-9  # relative: remaining components this close count as equal at a corner


CollisionMode = Mode
"""The former name of ``Mode``."""


def wrap_angle(angle: float) -> float:
    """angle wrapped to [-pi, pi)."""
    a = math.fmod(float(angle) + math.pi, _TWO_PI)
    if a < 0.0:
        a += _TWO_PI
    a -= math.pi
    if a >= math.pi:  # rounding of a tiny negative + 2 pi
        a -= _TWO_PI
    return a


def _as_action(action: npt.ArrayLike) -> np.ndarray | str:
    """float64 [3] or the reason the action is refused."""
    try:
        u = np.asarray(action, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as error:
        return f"it is not an array of numbers ({error})"
    if u.size != 3:
        return (
            f"it must hold exactly 3 numbers (u1, u2, u3), got shape "
            f"{np.shape(action)} ({u.size} values)"
        )
    if not np.all(np.isfinite(u)):
        return f"it holds a non-finite value: {u.tolist()}"
    return u


def clip_action(action: npt.ArrayLike) -> np.ndarray:
    """float64 [3]: the action clipped to [0, 1] x [0, 1] x [-1, 1]. Raises ValueError for an
    action that is not exactly three finite numbers."""
    u = _as_action(action)
    if isinstance(u, str):
        raise ValueError(f"invalid action {action!r}: {u}")
    return np.array([min(max(u[0], 0.0), 1.0), min(max(u[1], 0.0), 1.0), min(max(u[2], -1.0), 1.0)])


def commanded_motion(u: np.ndarray) -> tuple[float, float]:
    """(forward step in m, turn in rad) that a clipped action ``u`` commands: a turn by
    u3 * PHI_MAX if u1 > 0.5, else a step of u2 * S_MAX."""
    if u[0] > 0.5:
        return 0.0, float(u[2]) * PHI_MAX
    return float(u[1]) * S_MAX, 0.0


# --------------------------------------------------------------------------------------------
# motion


@dataclass(frozen=True, eq=False)
class MotionResult:
    """pose: float64 [3] after the step; translation: metres actually travelled (slide
    included); collided: the motion was cut short; points: float64 [K, 2] the polyline
    travelled (start, contact point, end of the slide; K >= 1), each segment inside the
    navigable grid."""

    pose: np.ndarray
    translation: float
    collided: bool
    points: np.ndarray


def apply_motion(
    grid: Grid, pose: npt.ArrayLike, action: npt.ArrayLike, mode: Mode | str
) -> MotionResult:
    """One step of the dynamics (module docstring) from ``pose`` (x, y, yaw) under ``action``
    (clipped here; ValueError if not three finite numbers) in collision ``mode``. Pure: the
    inputs are not modified. In ``ncns`` the returned pose is the contact point; ending the
    episode is the caller's business (``collided``)."""
    return _motion(
        grid, np.asarray(pose, dtype=np.float64).reshape(3), clip_action(action), Mode.parse(mode)
    )


def _motion(grid: Grid, pose: np.ndarray, u: np.ndarray, mode: Mode) -> MotionResult:
    """apply_motion on a pose [3] and an action already clipped."""
    x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
    a = np.array([x, y])
    if u[0] > 0.5:
        return MotionResult(
            np.array([x, y, wrap_angle(yaw + u[2] * PHI_MAX)]), 0.0, False, a[None].copy()
        )
    yaw = wrap_angle(yaw)
    s = float(u[1]) * S_MAX
    if s == 0.0:
        return MotionResult(np.array([x, y, yaw]), 0.0, False, a[None].copy())
    b = a + s * np.array([math.cos(yaw), math.sin(yaw)])
    t, face = first_contact_face(grid, a, b)
    if t >= 1.0:
        return MotionResult(np.array([b[0], b[1], yaw]), s, False, np.stack([a, b]))
    p1 = a + t * (b - a)
    travelled = t * s
    points = [a, p1]
    if mode is Mode.CS:
        rest = b - p1
        if face == "corner":
            ax_, ay_ = abs(rest[0]), abs(rest[1])
            tie = abs(ax_ - ay_) <= _CORNER_TIE * max(ax_, ay_)
            face = None if tie else 0 if ay_ > ax_ else 1
        slide: np.ndarray | None = None
        if face == 0:
            slide = np.array([0.0, rest[1]])
        elif face == 1:
            slide = np.array([rest[0], 0.0])
        if slide is not None and (slide[0] != 0.0 or slide[1] != 0.0):
            t2, _ = first_contact_face(grid, p1, p1 + slide)
            if t2 > 0.0:
                p2 = p1 + t2 * slide
                travelled += t2 * float(np.hypot(*slide))
                points.append(p2)
                p1 = p2
    return MotionResult(np.array([p1[0], p1[1], yaw]), travelled, True, np.stack(points))


# --------------------------------------------------------------------------------------------
# observation


def make_observation(
    camera: DepthCamera,
    pose: npt.ArrayLike,
    target_xy: npt.ArrayLike,
    prev_actions: npt.ArrayLike,
    step: int,
) -> dict:
    """The observation dict of the module docstring, for the robot at ``pose`` (x, y, yaw).

    target_xy: the target's world position (only x, y are read: [2] or [3]); prev_actions:
    float [3, 3], the last three clipped actions, newest first (copied); step: steps taken.
    """
    xyyaw = np.asarray(pose, dtype=np.float64).reshape(3)
    return observation_from_depth(
        camera.render(xyyaw[None])[0], xyyaw, target_xy, prev_actions, step
    )


def observation_from_depth(
    depth: np.ndarray | None,
    pose: npt.ArrayLike,
    target_xy: npt.ArrayLike,
    prev_actions: npt.ArrayLike,
    step: int,
) -> dict:
    """``make_observation`` with the depth image [H, W] already rendered from ``pose`` (batched
    stepping renders many poses in one call); None: an observation without ``depth``."""
    xyyaw = np.asarray(pose, dtype=np.float64).reshape(3)
    target = np.asarray(target_xy, dtype=np.float64).reshape(-1)
    vec = body_frame_vector(target, xyyaw)
    angle = body_frame_angle(vec)
    prev = np.array(prev_actions, dtype=np.float64).reshape(3, 3)
    values = (depth, vec, float(angle), prev, int(step))
    obs = dict(zip(OBSERVATION_KEYS, values, strict=True))  # the contract's keys, in order
    if depth is None:
        del obs["depth"]
    return obs


# --------------------------------------------------------------------------------------------
# episode simulator


@dataclass(frozen=True, eq=False)
class TargetSet:
    """The targets of an episode: positions float64 [K, 3] (world), normals float64 [K, 3]
    (n_T of surface targets, zero rows for point targets), surface bool [K]; ``tour``: from a
    ``TourEpisode`` (its observation holds the slots), not from a single-target ``Episode``."""

    positions: np.ndarray
    normals: np.ndarray
    surface: np.ndarray
    tour: bool

    @classmethod
    def of(cls, episode: Episode | TourEpisode) -> TargetSet:
        """The targets of an Episode (a set of one) or a TourEpisode."""
        positions = getattr(episode, "target_positions", None)
        if positions is None:
            single: Episode = episode  # type: ignore[assignment]
            return cls(
                np.asarray(single.target_position, dtype=np.float64).reshape(1, 3).copy(),
                np.asarray(single.target_normal, dtype=np.float64).reshape(1, 3).copy(),
                np.array([single.is_surface]),
                False,
            )
        tour: TourEpisode = episode  # type: ignore[assignment]
        return cls(
            np.asarray(positions, dtype=np.float64).reshape(-1, 3).copy(),
            np.asarray(tour.target_normals, dtype=np.float64).reshape(-1, 3).copy(),
            np.array([kind == "surface" for kind in tour.target_kinds]),
            True,
        )

    @property
    def count(self) -> int:
        return len(self.positions)

    def surface_normal(self, k: int) -> np.ndarray | None:
        """n_T of target k if it is a surface target, else None (the rules' argument)."""
        return self.normals[k] if self.surface[k] else None


class EpisodeSim:
    """One episode of the benchmark in a scene (module docstring for the rules).

    ``reset()`` returns the first observation; ``step(action)`` returns (observation, done,
    info). info: ``collided`` (this step was cut short), ``translation`` (m, this step),
    ``outcome``, ``steps``, ``path_length``, ``collisions``. Constructing renders nothing; call
    ``reset`` first. Calling ``step`` once the episode is over raises RuntimeError; ``reset``
    starts it again. ``depth_resolution`` is (height, width). The start pose is
    (start_position x, y, start_yaw wrapped to [-pi, pi)); a start that is not inside the
    navigable grid, or an episode of another scene, is refused with ValueError. ``episode``:
    an ``Episode`` or a ``TourEpisode`` (module docstring, Tours); the info of a tour's step
    also holds ``targets_seen`` (count) and ``newly_seen`` (the targets seen at this settle).
    """

    def __init__(
        self,
        context: SceneContext,
        episode: Episode | TourEpisode,
        mode: Mode | str,
        *,
        depth_resolution: tuple[int, int] = (128, 128),
        max_steps: int = MAX_STEPS,
        policy_name: str = "policy",
        success_test: Callable[[np.ndarray], bool] | None = None,
        conditions: Conditions = DEFAULT_CONDITIONS,
        noise_seed: int = 0,
        render_depth: bool = True,
    ) -> None:
        """success_test: an optional callable pose [3] -> bool replacing the visibility rule
        (training a point-goal navigation policy ends episodes near T instead); the benchmark
        itself never sets it; for a tour its verdict applies to every unseen target.
        conditions: the visibility rule and noise (module docstring); noise_seed: the seed of
        the episode's noise generators (read only with noise). max_steps: the step budget of
        a single-target episode; a tour's is its own ``max_steps``. render_depth: False for a
        policy that never reads the depth image (observations without ``depth``; ``camera``
        None: nothing is rendered)."""
        self.context = context
        self.conditions = conditions
        self.visibility = conditions.rule
        self._depth_noise = conditions.depth
        self._actuation = conditions.actuation
        self._noise = NoiseStreams(int(noise_seed))
        self._success_test = success_test
        self.episode = episode
        self.mode = Mode.parse(mode)
        height, width = (int(v) for v in depth_resolution)
        self.camera: DepthCamera | None = context.camera(height, width) if render_depth else None
        if int(max_steps) < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps!r}")
        self.targets = TargetSet.of(episode)
        budget = getattr(episode, "max_steps", None) if self.targets.tour else None
        self.max_steps = int(max_steps) if budget is None else int(budget)
        self.policy_name = str(policy_name)
        scene_id = getattr(context.scene, "scene_id", None)
        if scene_id is not None and episode.scene_id != scene_id:
            raise ValueError(
                f"episode {episode.episode_id!r} is in scene {episode.scene_id!r}, "
                f"the context holds scene {scene_id!r}"
            )
        self._floor = float(context.grid.floor_height)
        start = np.asarray(episode.start_position, dtype=np.float64).reshape(-1)[:2]
        if not segment_is_free(context.grid, start, start):
            raise ValueError(
                f"episode {episode.episode_id!r}: the start ({start[0]:.4f}, "
                f"{start[1]:.4f}) is not inside the navigable grid of this scene "
                "and spec"
            )
        self._start = np.array([start[0], start[1], wrap_angle(episode.start_yaw)])
        self._started = False
        self._clear()

    # -- state ------------------------------------------------------------------------------
    @property
    def pose(self) -> np.ndarray:
        return self._pose.copy()

    @property
    def steps(self) -> int:
        return self._steps

    @property
    def path_length(self) -> float:
        return self._path_length

    @property
    def collisions(self) -> int:
        return self._collisions

    @property
    def outcome(self) -> Outcome | None:
        return self._outcome

    @property
    def success(self) -> bool:
        return self._outcome is Outcome.SUCCESS

    @property
    def done(self) -> bool:
        return self._outcome is not None

    @property
    def trajectory(self) -> np.ndarray:
        """float64 [steps + 1, 3]: the poses from the start on."""
        return np.array(self._poses, dtype=np.float64)

    @property
    def target_position(self) -> np.ndarray:
        """float64 [3]: the current target (world): T of a single-target episode; of a tour,
        the one the single-target keys of the observation at the current pose hold."""
        return self.targets.positions[self.current_target].copy()

    @property
    def target_normal(self) -> np.ndarray:
        """float64 [3]: n_T of the current target (world), zero for a point target."""
        return self.targets.normals[self.current_target].copy()

    @property
    def current_target(self) -> int:
        """The index of the target the single-target keys hold: the unseen target nearest to
        the (estimated) position (module docstring); 0 for a single target."""
        return nearest_unseen(self.estimated_pose[:2], self.targets.positions, self._seen)

    @property
    def target_count(self) -> int:
        """K, the number of targets (1 for an ``Episode``)."""
        return self.targets.count

    @property
    def seen(self) -> np.ndarray:
        """bool [K]: the targets seen so far."""
        return self._seen.copy()

    @property
    def seen_order(self) -> tuple[int, ...]:
        """The targets in the order seen (those of one settle by index)."""
        return tuple(self._seen_order)

    @property
    def first_seen_steps(self) -> tuple[int, ...]:
        """Per target, the step at which it was first seen (0: from the start), -1 if never."""
        return tuple(int(v) for v in self._first_seen)

    # -- dynamics ---------------------------------------------------------------------------
    # reset() and step() are each two halves, public so that sos_bench.batchsim can run the
    # visibility test and the rendering of many episodes in one call between them: start() or
    # move(action), then settle(target_observable), then observation(depth).

    @property
    def awaits_visibility(self) -> bool:
        """After start() or move(): settle() needs the visibility rule's verdict from the
        current pose (False once the outcome cannot depend on it: an ncns collision)."""
        return self._pending and not (self._last_collided and self.mode is Mode.NCNS)

    @property
    def uses_visibility_rule(self) -> bool:
        """False when a success_test replaces the visibility rule (point-goal training)."""
        return self._success_test is None

    @property
    def unseen_targets(self) -> np.ndarray:
        """int [U]: the indices of the targets not yet seen (those a settle tests)."""
        return np.flatnonzero(~self._seen)

    def targets_observable(self) -> np.ndarray:
        """bool [K]: the success test of every unseen target from the current pose (the
        visibility rule, or the success_test); False for the targets already seen."""
        verdicts = np.zeros(self.targets.count, dtype=bool)
        unseen = self.unseen_targets
        if self._success_test is not None:
            verdicts[unseen] = bool(self._success_test(self._pose))
            return verdicts
        if unseen.size == 1:  # a single target: the call of one target, as it always was
            (k,) = unseen
            verdicts[k] = self.visibility.observable(
                self.context.caster,
                self._pose[None],
                self.targets.positions[k],
                self._floor,
                self.context.spec,
                self.targets.surface_normal(k),
            )[0]
        elif unseen.size:
            verdicts[unseen] = self.visibility.observable(
                self.context.caster,
                np.repeat(self._pose[None], unseen.size, axis=0),
                self.targets.positions[unseen],
                self._floor,
                self.context.spec,
                self.targets.normals[unseen] if self.targets.surface[unseen].any() else None,
            )
        return verdicts

    def target_observable(self) -> bool:
        """Whether any unseen target passes the success test from the current pose (for a
        single target: the success test)."""
        return bool(self.targets_observable().any())

    @property
    def estimated_pose(self) -> np.ndarray:
        """The pose the robot believes it has: the odometry estimate under actuation noise, else
        the true pose."""
        return self._pose.copy() if self._odometry is None else self._odometry.pose.copy()

    def observation(self, depth: np.ndarray | None = None) -> dict:
        """The observation at the current pose; ``depth`` [H, W] (noise-free) if already
        rendered. Its ``target_normal`` is in the body frame of the pose the observation's
        ``target_vector`` uses; a tour's also holds ``observation.TOUR_FIELDS``."""
        targets = self.targets
        if not self.conditions.noisy:
            pose = self._pose
            target = nearest_unseen(pose[:2], targets.positions, self._seen)
            xyz = targets.positions[target]
            if depth is None and self.camera is not None:
                obs = make_observation(self.camera, pose, xyz, self._prev, self._steps)
            else:
                obs = observation_from_depth(depth, pose, xyz, self._prev, self._steps)
        else:
            if depth is None and self.camera is not None:
                depth = self.camera.render(self._pose[None])[0]
            if self._depth_noise is not None and depth is not None:
                depth = self._depth_noise.apply(depth, self._depth_rng, self.context.spec.max_depth)
            pose = self.estimated_pose
            target = nearest_unseen(pose[:2], targets.positions, self._seen)
            xyz = targets.positions[target]
            obs = observation_from_depth(depth, pose, xyz, self._prev, self._steps)
        obs[TARGET_NORMAL.key] = body_frame_normal(targets.normals[target], float(pose[2]))
        if targets.tour:
            obs.update(tour_slots(pose, targets.positions, targets.normals, self._seen))
        return obs

    def _clear(self) -> None:
        self._pose = self._start.copy()
        self._steps = 0
        self._path_length = 0.0
        self._collisions = 0
        self._prev = np.zeros((3, 3))
        self._poses = [self._pose.copy()]
        self._outcome: Outcome | None = None
        self._pending = False
        self._last_collided = False
        self._last_translation = 0.0
        self._seen = np.zeros(self.targets.count, dtype=bool)
        self._first_seen = np.full(self.targets.count, -1, dtype=np.int64)
        self._seen_order: list[int] = []
        self._newly_seen: tuple[int, ...] = ()
        self._depth_rng, self._actuation_rng, self._odometry_rng = self._noise.fresh()
        self._odometry = None if self._actuation is None else Odometry(self._start)

    def reset(self) -> dict:
        """Start (or restart) the episode at its start pose; the first observation. The episode
        may be over at once (outcome "success" at step 0) if every target is seen from the
        start."""
        self.start()
        self.settle(self.targets_observable())
        return self.observation()

    def step(self, action: npt.ArrayLike) -> tuple[dict, bool, dict]:
        self.move(action)
        info = self.settle(self.targets_observable() if self.awaits_visibility else False)
        return self.observation(), self._outcome is not None, info

    def start(self) -> None:
        """The first half of reset(): the robot at its start pose, the outcome undecided."""
        self._clear()
        self._started = True
        self._pending = True

    def _refuse(self, reason: str) -> PolicyError:
        return PolicyError(
            f"policy {self.policy_name!r} returned an invalid action at step "
            f"{self._steps} of episode {self.episode.episode_id!r}: {reason}"
        )

    def move(self, action: npt.ArrayLike) -> MotionResult:
        """The first half of step(action): the motion, the outcome undecided until settle()."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if self._outcome is not None:
            raise RuntimeError(
                f"episode {self.episode.episode_id!r} is over "
                f"({self._outcome}); call reset() to start it again"
            )
        if self._pending:
            raise RuntimeError("settle() the previous start() or move() first")
        u = _as_action(action)
        if isinstance(u, str):
            raise self._refuse(u)
        u = clip_action(u)
        if self._actuation is None:
            res = _motion(self.context.grid, self._pose, u, self.mode)
        else:
            res = self._noisy_motion(u)
        self._pose = res.pose
        self._steps += 1
        self._path_length += res.translation
        self._collisions += int(res.collided)
        self._prev[1:] = self._prev[:-1].copy()
        self._prev[0] = u
        self._poses.append(res.pose.copy())
        self._pending = True
        self._last_collided = res.collided
        self._last_translation = res.translation
        return res

    def _noisy_motion(self, u: np.ndarray) -> MotionResult:
        """The executed motion of the clipped action u under actuation noise (noise.py), its
        translation collision-tested on the true pose; the odometry integrates its measure."""
        noise, grid = self._actuation, self.context.grid
        assert noise is not None and self._odometry is not None
        x, y, yaw = (float(v) for v in self._pose)
        step, turn = commanded_motion(u)
        along, lateral, d_yaw = noise.executed(self._actuation_rng, step, turn)
        length = math.hypot(along, lateral)
        if length > 0.0:
            heading = wrap_angle(yaw + math.atan2(lateral, along))
            moved = _motion(
                grid, np.array([x, y, heading]), np.array([0.0, length / S_MAX, 0.0]), self.mode
            )
            translation, collided, points = moved.translation, moved.collided, moved.points
            x1, y1 = float(moved.pose[0]), float(moved.pose[1])
        else:
            translation, collided, points = 0.0, False, np.array([[x, y]])
            x1, y1 = x, y
        yaw1 = wrap_angle(yaw + d_yaw)
        c, s = math.cos(yaw), math.sin(yaw)
        forward, side = c * (x1 - x) + s * (y1 - y), -s * (x1 - x) + c * (y1 - y)
        turned = wrap_angle(yaw1 - yaw)
        e_forward, e_side, e_yaw = noise.odometry_error(self._odometry_rng, translation, turned)
        self._odometry.integrate(forward + e_forward, side + e_side, turned + e_yaw)
        return MotionResult(np.array([x1, y1, yaw1]), translation, collided, points)

    def settle(self, target_observable: bool | npt.ArrayLike) -> dict:
        """The second half of reset() or step(): decide the outcome, given which targets are
        observable from the current pose (read only when ``awaits_visibility``): bool [K], one
        verdict per target (those of targets already seen are ignored), or one bool for every
        unseen target (a single target's verdict). Returns step()'s info dict."""
        if not self._pending:
            raise RuntimeError("settle() follows start() or move()")
        self._pending = False
        self._newly_seen = ()
        if self._steps == 0:
            self._see(target_observable)
            self._outcome = Outcome.SUCCESS if self._seen.all() else None
        elif self._last_collided and self.mode is Mode.NCNS:
            self._outcome = Outcome.COLLISION
        elif self._see(target_observable):
            self._outcome = Outcome.SUCCESS
        elif self._steps >= self.max_steps:
            self._outcome = Outcome.TIMEOUT
        info: dict[str, Any] = {
            "collided": self._last_collided,
            "translation": self._last_translation,
            "outcome": self._outcome,
            "steps": self._steps,
            "path_length": self._path_length,
            "collisions": self._collisions,
        }
        if self.targets.tour:
            info["targets_seen"] = int(self._seen.sum())
            info["newly_seen"] = self._newly_seen
        return info

    def _see(self, verdicts: bool | npt.ArrayLike) -> bool:
        """Mark the unseen targets whose verdict is True as seen at this step; whether every
        target is now seen."""
        count = self.targets.count
        observed = np.asarray(verdicts, dtype=bool).reshape(-1)
        if observed.size not in (1, count):
            raise ValueError(f"settle() takes 1 or {count} verdicts, got {observed.size}")
        new = np.flatnonzero(np.broadcast_to(observed, (count,)) & ~self._seen)
        if new.size:
            self._seen[new] = True
            self._first_seen[new] = self._steps
            self._seen_order.extend(int(k) for k in new)
            self._newly_seen = tuple(int(k) for k in new)
        return bool(self._seen.all())
