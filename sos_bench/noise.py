"""Seeded sensor and actuation noise (docs/spec.md section 15): what the robot perceives and how
it moves, never what the benchmark judges (success, collisions and path length are computed on
the true pose and the noise-free scene).

Depth noise (``DEPTH_NOISE_MODELS``, ``--depth-noise``) corrupts the policy's depth image. For a
true z-depth z of a pixel, in this order:

1. axial error: z + sigma(z) n with n ~ N(0, 1) and sigma(z) = sigma_0 + sigma_2 (z - z_0)^2
   (stereo: sigma_0 = z_0 = 0 and sigma_2 = sigma_disparity / (focal_px baseline), the error
   of a disparity measured to sigma_disparity pixels);
2. quantisation (when ``disparity_step`` is set): the disparity focal_px baseline / z rounded
   to a multiple of disparity_step pixels, turned back into a depth;
3. missing pixels read 0 (as real depth cameras and habitat-sim's noisy depth report them):
   those whose true depth is outside [min_range, max_range], those whose ray hit nothing
   (max_depth: no surface to measure), and, with probability ``edge_dropout``, edge pixels:
   a 4-neighbour's true depth differs by more than ``edge_jump`` times the pixel's own;
4. the result clipped to [0, max_depth].

Actuation noise (``ACTUATION_NOISE_MODELS``, ``--actuation-noise``) makes the executed motion
differ from the commanded one, in habitat-sim's PyRobot form: a move of s metres is executed as
a translation of (s + e_along, e_lateral) in the body frame followed by a rotation e_yaw; a
turn of phi as a translation (e_along, e_lateral) followed by a rotation phi + e_yaw. Each e is
a Gaussian truncated to +-3 standard deviations (and e_along > -0.95 s for a move, e_yaw >
-0.95 |phi| for a turn: the robot never reverses), with the model's mean and standard
deviation scaled by s / reference_step (or |phi| / reference_turn), so that a zero command
stays still; a turn's e_yaw takes the sign of phi. The translation is collision-tested like any
move (sim.py); a cut-short translation counts as a collision.

Odometry: with actuation noise the policy's target vector and angle come from a pose estimate
that starts at the true start pose and integrates each step's true body-frame motion with a
Gaussian error: standard deviation ``odometry_translation`` per metre travelled on each
translation component, and ``odometry_rotation`` per radian turned plus
``odometry_rotation_per_m`` per metre travelled on the heading. The error accumulates: the
estimate drifts.

Every draw comes from the episode's own generators (``NoiseStreams``, spawned from its seed),
so the same command gives the same bytes, whatever the batch or the number of workers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ConditionError, did_you_mean

__all__ = [
    "ACTUATION_NOISE_MODELS",
    "DEPTH_NOISE_MODELS",
    "ActuationNoise",
    "DepthNoise",
    "NoiseStreams",
    "Odometry",
    "actuation_noise_model",
    "depth_noise_model",
    "truncated_normal",
]

NONE = "none"
"""The name of 'no noise', the default of both options."""


# --------------------------------------------------------------------------------------------
# depth


@dataclass(frozen=True)
class DepthNoise:
    """A depth noise model (module docstring for the steps); lengths in metres."""

    name: str
    sigma_0: float
    sigma_2: float
    z_0: float
    min_range: float
    max_range: float
    edge_jump: float
    edge_dropout: float
    focal_baseline: float
    """focal length (px) x baseline (m) of the modelled sensor: the disparity is this / z."""
    disparity_step: float | None
    source: str

    def sigma(self, z: np.ndarray | float) -> np.ndarray:
        """The standard deviation of the axial error at true depth z (m)."""
        return self.sigma_0 + self.sigma_2 * (np.asarray(z, dtype=np.float64) - self.z_0) ** 2

    def apply(self, depth: np.ndarray, rng: np.random.Generator, max_depth: float) -> np.ndarray:
        """float32 [H, W]: the noisy image of the true depth image [H, W]. Always draws H x W
        normals then H x W uniforms from rng, whatever the image holds."""
        z = np.asarray(depth, dtype=np.float64)
        normal = rng.standard_normal(z.shape)
        uniform = rng.random(z.shape)
        noisy = z + self.sigma(z) * normal
        if self.disparity_step is not None:
            with np.errstate(divide="ignore"):
                disparity = self.focal_baseline / np.maximum(noisy, 1e-6)
            steps = np.maximum(np.round(disparity / self.disparity_step), 1.0)
            noisy = self.focal_baseline / (steps * self.disparity_step)
        missing = (z < self.min_range) | (z > self.max_range) | (z >= max_depth)
        missing |= edge_pixels(z, self.edge_jump) & (uniform < self.edge_dropout)
        noisy[missing] = 0.0
        return np.clip(noisy, 0.0, max_depth).astype(np.float32)


def edge_pixels(depth: np.ndarray, jump: float) -> np.ndarray:
    """bool [H, W]: pixels with a 4-neighbour whose depth differs by more than jump x their own."""
    z = np.asarray(depth, dtype=np.float64)
    edge = np.zeros(z.shape, dtype=bool)
    vertical = np.abs(np.diff(z, axis=0))
    horizontal = np.abs(np.diff(z, axis=1))
    edge[:-1] |= vertical > jump * z[:-1]
    edge[1:] |= vertical > jump * z[1:]
    edge[:, :-1] |= horizontal > jump * z[:, :-1]
    edge[:, 1:] |= horizontal > jump * z[:, 1:]
    return edge


_ZED_FOCAL_PX = 640.0 / math.tan(math.radians(110.0) / 2.0)  # 1280-px-wide image, 110 deg HFOV
_ZED_BASELINE = 0.12
_STEREO_DISPARITY_SIGMA = 0.2  # px

STEREO = DepthNoise(
    name="stereo",
    sigma_0=0.0,
    sigma_2=_STEREO_DISPARITY_SIGMA / (_ZED_FOCAL_PX * _ZED_BASELINE),
    z_0=0.0,
    min_range=0.3,
    max_range=20.0,
    edge_jump=0.1,
    edge_dropout=0.5,
    focal_baseline=_ZED_FOCAL_PX * _ZED_BASELINE,
    disparity_step=None,
    source="a ZED 2i (the paper's camera, IV-C): 0.12 m baseline, 110 deg HFOV at 1280 px, "
    "0.3-20 m range (Stereolabs datasheet); 0.2 px disparity error, edge rule: our choice",
)
KINECT = DepthNoise(
    name="kinect",
    sigma_0=0.0012,
    sigma_2=0.0019,
    z_0=0.4,
    min_range=0.8,
    max_range=4.0,
    edge_jump=0.1,
    edge_dropout=0.7,
    focal_baseline=580.0 * 0.075,
    disparity_step=1.0 / 8.0,
    source="Kinect v1: axial sigma from Nguyen, Izadi, Lovell 2012 (3DIMPVT), 0.8-4 m default "
    "range (Microsoft), 580 px x 0.075 m and 1/8 px disparity steps (Khoshelham, Elberink "
    "2012, Sensors); edge rule: our choice",
)
DEPTH_NOISE_MODELS: dict[str, DepthNoise | None] = {NONE: None, "stereo": STEREO, "kinect": KINECT}
"""The depth noise models by name (``none``: the noise-free image, the default)."""


def depth_noise_model(model: DepthNoise | str | None) -> DepthNoise | None:
    """The model named ``model`` (None or "none": no noise); ConditionError for an unknown name."""
    if model is None or isinstance(model, DepthNoise):
        return model
    if str(model) not in DEPTH_NOISE_MODELS:
        raise ConditionError(
            f"unknown depth noise model {model!r}; use one of {', '.join(DEPTH_NOISE_MODELS)}."
            + did_you_mean(model, DEPTH_NOISE_MODELS)
        )
    return DEPTH_NOISE_MODELS[str(model)]


# --------------------------------------------------------------------------------------------
# actuation and odometry


def truncated_normal(rng: np.random.Generator, mean: float, std: float, low: float) -> float:
    """A draw of N(mean, std^2) truncated to [max(low, mean - 3 std), mean + 3 std] (rejection
    sampling; ``mean`` itself when std is 0)."""
    if std <= 0.0:
        return float(max(mean, low))
    lo, hi = max(low, mean - 3.0 * std), mean + 3.0 * std
    while True:
        value = float(rng.normal(mean, std))
        if lo <= value <= hi:
            return value


@dataclass(frozen=True)
class ActuationNoise:
    """An actuation and odometry noise model (module docstring). Means and standard deviations
    are (along, lateral) metres and yaw radians, for a move of ``reference_step`` metres
    (``move_*``) or a turn of ``reference_turn`` radians (``turn_*``)."""

    name: str
    move_translation_mean: tuple[float, float]
    move_translation_std: tuple[float, float]
    move_yaw_mean: float
    move_yaw_std: float
    turn_translation_mean: tuple[float, float]
    turn_translation_std: tuple[float, float]
    turn_yaw_mean: float
    turn_yaw_std: float
    reference_step: float
    reference_turn: float
    odometry_translation: float
    odometry_rotation: float
    odometry_rotation_per_m: float
    source: str

    def executed(
        self, rng: np.random.Generator, step: float, turn: float
    ) -> tuple[float, float, float]:
        """(along, lateral, yaw) of the motion executed for a commanded move of ``step`` metres
        (turn 0) or turn of ``turn`` radians (step 0), in the body frame before the motion."""
        if step > 0.0:
            k = step / self.reference_step
            along = truncated_normal(
                rng,
                k * self.move_translation_mean[0],
                k * self.move_translation_std[0],
                -0.95 * step,
            )
            lateral = truncated_normal(
                rng, k * self.move_translation_mean[1], k * self.move_translation_std[1], -math.inf
            )
            yaw = truncated_normal(rng, k * self.move_yaw_mean, k * self.move_yaw_std, -math.inf)
            return step + along, lateral, yaw
        if turn != 0.0:
            k = abs(turn) / self.reference_turn
            along = truncated_normal(
                rng, k * self.turn_translation_mean[0], k * self.turn_translation_std[0], -math.inf
            )
            lateral = truncated_normal(
                rng, k * self.turn_translation_mean[1], k * self.turn_translation_std[1], -math.inf
            )
            yaw = truncated_normal(
                rng, k * self.turn_yaw_mean, k * self.turn_yaw_std, -0.95 * abs(turn)
            )
            return along, lateral, turn + (yaw if turn > 0 else -yaw)
        return 0.0, 0.0, 0.0

    def odometry_error(
        self, rng: np.random.Generator, travelled: float, turned: float
    ) -> tuple[float, float, float]:
        """(forward, lateral, yaw) error of the odometry's measure of a step that travelled
        ``travelled`` metres and turned ``turned`` radians. Always three normal draws."""
        n = rng.standard_normal(3)
        t_std = self.odometry_translation * travelled
        r_std = self.odometry_rotation * abs(turned) + self.odometry_rotation_per_m * travelled
        return float(n[0] * t_std), float(n[1] * t_std), float(n[2] * r_std)


# habitat-sim's LoCoBot / ILQR model (src_python/habitat_sim/agent/controls/
# pyrobot_noisy_controls.py); its second vector is passed as a diagonal covariance there, so the
# standard deviations are its square roots.
LOCOBOT = ActuationNoise(
    name="locobot",
    move_translation_mean=(0.014, 0.009),
    move_translation_std=(math.sqrt(0.006), math.sqrt(0.005)),
    move_yaw_mean=0.008,
    move_yaw_std=math.sqrt(0.004),
    turn_translation_mean=(0.003, 0.003),
    turn_translation_std=(math.sqrt(0.002), math.sqrt(0.003)),
    turn_yaw_mean=0.023,
    turn_yaw_std=math.sqrt(0.012),
    reference_step=0.25,
    reference_turn=math.radians(30.0),
    odometry_translation=0.02,
    odometry_rotation=0.02,
    odometry_rotation_per_m=0.01,
    source="habitat-sim's PyRobot LoCoBot ILQR noise model (pyrobot_noisy_controls.py); "
    "reference step 0.25 m and turn 30 deg, odometry drift 2 % of distance and of rotation "
    "plus 0.01 rad/m: our choice",
)
ACTUATION_NOISE_MODELS: dict[str, ActuationNoise | None] = {NONE: None, "locobot": LOCOBOT}
"""The actuation noise models by name (``none``: motion as commanded, exact odometry)."""


def actuation_noise_model(model: ActuationNoise | str | None) -> ActuationNoise | None:
    """The model named ``model`` (None or "none": no noise); ConditionError for an unknown name."""
    if model is None or isinstance(model, ActuationNoise):
        return model
    if str(model) not in ACTUATION_NOISE_MODELS:
        raise ConditionError(
            f"unknown actuation noise model {model!r}; use one of "
            f"{', '.join(ACTUATION_NOISE_MODELS)}." + did_you_mean(model, ACTUATION_NOISE_MODELS)
        )
    return ACTUATION_NOISE_MODELS[str(model)]


class Odometry:
    """The pose estimate: starts at a pose, then integrates measured body-frame motions."""

    def __init__(self, pose: np.ndarray) -> None:
        self.pose = np.asarray(pose, dtype=np.float64).reshape(3).copy()

    def integrate(self, forward: float, lateral: float, yaw: float) -> None:
        x, y, heading = self.pose
        c, s = math.cos(heading), math.sin(heading)
        a = math.fmod(heading + yaw + math.pi, 2.0 * math.pi)
        a = a + 2.0 * math.pi if a < 0.0 else a
        self.pose = np.array(
            [x + c * forward - s * lateral, y + s * forward + c * lateral, a - math.pi]
        )


@dataclass(frozen=True)
class NoiseStreams:
    """The generators of one episode's noise, spawned from its seed: depth, actuation, odometry
    (``fresh`` makes new ones, the same at every reset)."""

    seed: int

    def fresh(self) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
        depth, actuation, odometry = np.random.SeedSequence(self.seed).spawn(3)
        return (
            np.random.default_rng(depth),
            np.random.default_rng(actuation),
            np.random.default_rng(odometry),
        )
