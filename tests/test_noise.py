"""Depth and actuation noise (sos_bench.noise) against their formulas, and in the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hand_made import hand_made_episode

from sos_bench.conditions import DEFAULT_CONDITIONS, Conditions
from sos_bench.context import SceneContext
from sos_bench.errors import ConditionError
from sos_bench.freespace import segment_is_free
from sos_bench.noise import (
    KINECT,
    LOCOBOT,
    STEREO,
    Odometry,
    actuation_noise_model,
    depth_noise_model,
    edge_pixels,
    truncated_normal,
)
from sos_bench.scenes.analytic import empty_room
from sos_bench.sim import EpisodeSim

MAX_DEPTH = 10.0


def _truncated_variance_factor(k: float = 3.0) -> float:
    """Var of N(0, 1) truncated to [-k, k]: 1 - 2 k phi(k) / (2 Phi(k) - 1)."""
    phi = math.exp(-k * k / 2) / math.sqrt(2 * math.pi)
    mass = math.erf(k / math.sqrt(2))
    return 1.0 - 2.0 * k * phi / mass


# --------------------------------------------------------------------------------------------
# depth


@pytest.mark.parametrize("z", [2.0, 4.0])
def test_stereo_error_has_the_formula_mean_and_variance(z):
    # sigma(z) = z^2 x 0.2 px / (f b), f = 640 / tan(55 deg) = 448.1 px, b = 0.12 m
    sigma = z * z * 0.2 / (640.0 / math.tan(math.radians(55.0)) * 0.12)
    assert STEREO.sigma(z) == pytest.approx(sigma, rel=1e-12)
    assert {2.0: 0.01488, 4.0: 0.05951}[z] == pytest.approx(sigma, abs=1e-5)
    n = 200 * 200
    noisy = STEREO.apply(np.full((200, 200), z, np.float32), np.random.default_rng(7), MAX_DEPTH)
    assert noisy.dtype == np.float32 and np.count_nonzero(noisy == 0) == 0
    err = noisy.astype(np.float64) - z
    assert abs(err.mean()) < 4 * sigma / math.sqrt(n)
    assert err.var() == pytest.approx(sigma**2, rel=4 * math.sqrt(2 / n))


def test_kinect_sigma_and_disparity_quantisation():
    # Nguyen et al. 2012: 0.0012 + 0.0019 (z - 0.4)^2 -> 6.06 mm at 2 m, 25.8 mm at 4 m
    assert KINECT.sigma(2.0) == pytest.approx(0.0012 + 0.0019 * 1.6**2)
    assert KINECT.sigma(4.0) == pytest.approx(0.025824, abs=1e-9)
    noisy = KINECT.apply(np.full((100, 100), 2.0, np.float32), np.random.default_rng(1), MAX_DEPTH)
    disparity = 580.0 * 0.075 / noisy.astype(np.float64)  # 21.75 px at 2 m
    eighths = disparity * 8
    assert np.abs(eighths - np.round(eighths)).max() < 1e-3  # on the 1/8 px grid
    # the step between neighbouring depths at 2 m: z^2 / (f b) / 8 = 11.5 mm
    levels = np.unique(np.round(noisy, 5))
    assert 2 <= len(levels) <= 12
    assert np.diff(levels).min() == pytest.approx(4.0 / 43.5 / 8, rel=0.05)


def test_missing_pixels_beyond_range_on_a_miss_and_at_edges():
    rng = np.random.default_rng(0)
    # beyond range, below range, a ray that hit nothing (max_depth): all missing (0)
    assert not KINECT.apply(np.full((8, 8), 5.0, np.float32), rng, MAX_DEPTH).any()
    assert not KINECT.apply(np.full((8, 8), 0.6, np.float32), rng, MAX_DEPTH).any()
    assert not STEREO.apply(np.full((8, 8), 0.2, np.float32), rng, MAX_DEPTH).any()
    assert not STEREO.apply(np.full((8, 8), MAX_DEPTH, np.float32), rng, MAX_DEPTH).any()
    # a step from 1 m to 3 m between columns 1 and 2: those two columns are edges
    image = np.ones((5000, 4), np.float32)
    image[:, 2:] = 3.0
    edges = edge_pixels(image, 0.1)
    assert edges[:, 1:3].all() and not edges[:, [0, 3]].any()
    for model in (STEREO, KINECT):
        noisy = model.apply(image, np.random.default_rng(5), MAX_DEPTH)
        rate = np.mean(noisy[:, 1:3] == 0)
        assert rate == pytest.approx(model.edge_dropout, abs=4 * math.sqrt(0.25 / 10000))
        assert np.count_nonzero(noisy[:, [0, 3]] == 0) == 0


def test_depth_noise_is_seeded_and_draws_a_fixed_amount():
    image = np.linspace(0.5, 9.0, 64 * 64, dtype=np.float32).reshape(64, 64)
    a = STEREO.apply(image, np.random.default_rng(3), MAX_DEPTH)
    b = STEREO.apply(image, np.random.default_rng(3), MAX_DEPTH)
    assert a.tobytes() == b.tobytes()
    rng1, rng2 = np.random.default_rng(9), np.random.default_rng(9)
    KINECT.apply(image, rng1, MAX_DEPTH)
    KINECT.apply(np.zeros_like(image), rng2, MAX_DEPTH)  # whatever the content
    assert rng1.random() == rng2.random()


def test_models_by_name():
    assert depth_noise_model("none") is None and depth_noise_model("stereo") is STEREO
    assert actuation_noise_model("locobot") is LOCOBOT and actuation_noise_model(None) is None
    with pytest.raises(ConditionError, match=r"unknown depth noise model 'kinnect'.*'kinect'"):
        depth_noise_model("kinnect")
    with pytest.raises(ConditionError, match="unknown actuation noise model"):
        Conditions(actuation_noise="spot")
    assert DEFAULT_CONDITIONS.record() is None and DEFAULT_CONDITIONS.is_default
    assert Conditions(visibility="depth").record() == {
        "visibility": "depth",
        "depth_noise": "none",
        "actuation_noise": "none",
    }
    assert Conditions.from_record(None) == DEFAULT_CONDITIONS


# --------------------------------------------------------------------------------------------
# actuation and odometry


def test_truncated_normal_stays_within_three_sigma_and_the_lower_bound():
    rng = np.random.default_rng(0)
    draws = np.array([truncated_normal(rng, 1.0, 2.0, -2.0) for _ in range(5000)])
    assert draws.min() >= -2.0 and draws.max() <= 7.0
    assert truncated_normal(rng, 0.5, 0.0, -1.0) == 0.5


def test_a_reference_move_has_habitats_mean_and_variance():
    # a 0.25 m move: along error mean 0.014 m, std sqrt(0.006) (habitat passes it as a
    # variance), truncated at +-3 sigma (the -0.95 s bound lies below mean - 3 sigma)
    rng = np.random.default_rng(11)
    n = 20000
    draws = np.array([LOCOBOT.executed(rng, 0.25, 0.0) for _ in range(n)])
    factor = _truncated_variance_factor()
    for k, (mean, var) in enumerate([(0.25 + 0.014, 0.006), (0.009, 0.005), (0.008, 0.004)]):
        assert draws[:, k].mean() == pytest.approx(mean, abs=4 * math.sqrt(var / n))
        assert draws[:, k].var() == pytest.approx(var * factor, rel=0.05)
    # half the step: means and standard deviations halve
    half = np.array([LOCOBOT.executed(rng, 0.125, 0.0) for _ in range(n)])
    assert half[:, 1].mean() == pytest.approx(0.0045, abs=4 * math.sqrt(0.005 / 4 / n))
    assert half[:, 1].std() == pytest.approx(math.sqrt(0.005 * factor) / 2, rel=0.05)
    assert LOCOBOT.executed(rng, 0.0, 0.0) == (0.0, 0.0, 0.0)


def test_a_turn_overshoots_in_its_own_direction():
    rng = np.random.default_rng(2)
    turn = math.radians(30)
    left = np.array([LOCOBOT.executed(rng, 0.0, turn)[2] for _ in range(20000)])
    right = np.array([LOCOBOT.executed(rng, 0.0, -turn)[2] for _ in range(20000)])
    # mean 0.023 rad, std sqrt(0.012); the lower bound -0.95 x 30 deg = -0.497 rad is below
    # mean - 3 sigma = -0.306: symmetric truncation, mean kept
    assert left.mean() - turn == pytest.approx(0.023, abs=4 * math.sqrt(0.012 / 20000))
    assert right.mean() + turn == pytest.approx(-0.023, abs=4 * math.sqrt(0.012 / 20000))
    assert left.min() > 0 and right.max() < 0  # never turns the other way


def test_odometry_error_and_drift_grow_with_the_distance():
    rng = np.random.default_rng(4)
    errors = np.array([LOCOBOT.odometry_error(rng, 0.35, 0.0) for _ in range(20000)])
    assert errors[:, 0].std() == pytest.approx(0.02 * 0.35, rel=0.05)
    assert errors[:, 2].std() == pytest.approx(0.01 * 0.35, rel=0.05)
    turning = np.array([LOCOBOT.odometry_error(rng, 0.0, 0.5) for _ in range(20000)])
    assert turning[:, 2].std() == pytest.approx(0.02 * 0.5, rel=0.05)
    assert not turning[:, :2].any()
    # 20 straight 0.35 m steps measured with the error: along-track drift std sqrt(20) x 7 mm
    finals = []
    for _ in range(2000):
        odo = Odometry(np.zeros(3))
        for _ in range(20):
            e = LOCOBOT.odometry_error(rng, 0.35, 0.0)
            odo.integrate(0.35 + e[0], e[1], e[2])
        finals.append(odo.pose)
    finals = np.array(finals)
    assert finals[:, 0].mean() == pytest.approx(7.0, abs=0.01)
    assert finals[:, 0].std() == pytest.approx(math.sqrt(20) * 0.007, rel=0.1)
    assert finals[:, 1].std() > math.sqrt(20) * 0.007  # heading errors add lateral drift


def make_episode(start_xy, yaw, target, scene_id="empty-room"):
    return hand_made_episode(start_xy, yaw, target, scene_id=scene_id)


@pytest.fixture(scope="module")
def room():
    return SceneContext.from_scene(empty_room())


def test_the_simulator_moves_noisily_on_the_true_pose_and_observes_through_odometry(room):
    episode = make_episode((0.5, 1.5), 0.0, (5.0, 0.2, 1.0))  # behind the wall x = 4
    noisy = Conditions(actuation_noise="locobot")
    sim = EpisodeSim(room, episode, "cs", conditions=noisy, noise_seed=3)
    clean = EpisodeSim(room, episode, "cs")
    obs = sim.reset()
    assert np.array_equal(sim.estimated_pose, sim.pose)
    assert obs["target_vector"].tobytes() == clean.reset()["target_vector"].tobytes()
    gaps = []
    for k in range(40):
        action = [0.0, 1.0, 0.0] if k % 4 else [1.0, 0.0, 0.7]
        obs, _, _ = sim.step(action)
        pose, est = sim.pose, sim.estimated_pose
        assert segment_is_free(room.grid, pose[:2], pose[:2])  # never leaves free space
        # the observation is T seen from the estimate, not from the true pose
        c, s = math.cos(est[2]), math.sin(est[2])
        d = np.array([5.0 - est[0], 0.2 - est[1]])
        np.testing.assert_allclose(
            obs["target_vector"], [c * d[0] + s * d[1], -s * d[0] + c * d[1]], atol=1e-12
        )
        gaps.append(math.hypot(*(est[:2] - pose[:2])))
    assert sim.collisions > 0  # it drove into the walls, on the true pose
    assert gaps[-1] > 0 and max(gaps) > 0.005
    # the same seed: the same run; a reset restarts the same noise
    again = EpisodeSim(room, episode, "cs", conditions=noisy, noise_seed=3)
    again.reset()
    sim.reset()
    for k in range(10):
        action = [0.0, 1.0, 0.0] if k % 4 else [1.0, 0.0, 0.7]
        a, b = sim.step(action), again.step(action)
        assert a[0]["target_vector"].tobytes() == b[0]["target_vector"].tobytes()
    assert sim.trajectory.tobytes() == again.trajectory.tobytes()


def test_depth_noise_reaches_the_observation_not_the_success_test(room):
    target = (3.5, 1.5, 1.25)
    episode = make_episode((0.5, 1.5), math.pi, target)  # facing away
    sim = EpisodeSim(
        room, episode, "cns", conditions=Conditions(depth_noise="stereo"), noise_seed=1
    )
    clean = EpisodeSim(room, episode, "cns")
    noisy_obs, clean_obs = sim.reset(), clean.reset()
    assert noisy_obs["depth"].shape == clean_obs["depth"].shape
    assert not np.array_equal(noisy_obs["depth"], clean_obs["depth"])
    assert noisy_obs["target_vector"].tobytes() == clean_obs["target_vector"].tobytes()
    while not clean.done:  # turn around: both succeed at the same step
        a, b = sim.step([1.0, 0.0, 1.0]), clean.step([1.0, 0.0, 1.0])
        assert a[1] == b[1]
    assert sim.success and clean.success and sim.steps == clean.steps == 3  # 135 deg: T 45 deg off


def test_the_simulators_success_test_is_the_rule_of_its_conditions():
    # the thin pole of tests/test_visibility.py: from (1, 2), T at column 64.9 is seen by the
    # line of sight and by the 5 x 5 window, not by its own pixel (the pole's)
    from sos_bench.scenes.analytic import room_walls, scene_from_boxes

    scene = scene_from_boxes(
        "boxes",
        (-0.1, -0.1),
        (6.1, 4.1),
        [*room_walls(0.0, 0.0, 6.0, 4.0), ((2.995, 2.008, 0.0), (3.005, 2.017, 2.5))],
    )
    context = SceneContext.from_scene(scene)
    yaw = math.atan(0.9 / 64.0)
    episode = make_episode((1.0, 2.0), yaw, (5.0, 2.0, 1.2), scene_id="boxes")
    outcomes = {}
    for rule in ("geometric", "depth", "depth5x5"):
        sim = EpisodeSim(context, episode, "cns", conditions=Conditions(visibility=rule))
        sim.reset()
        outcomes[rule] = sim.success
    assert outcomes == {"geometric": True, "depth": False, "depth5x5": True}
