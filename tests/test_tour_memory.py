"""The odometry on tours (issue 29): sos_bench.memory takes the robot's pose from a landmark fixed
in the world all episode (``landmark_vector``: tour slot 0), not from the single-target keys,
which on a tour hold the nearest unseen target and switch when one is seen. Its estimated pose
is the true pose in the start frame across every switch, its current target is the target the
keys hold, and obstacle-avoider (whose goal that is) runs a tour episode of the committed test
split to its end; before, its pose jumped at the first switch and it failed at
small_house_collision:0000 step 15 (IndexError). The committed tour rows of the policies that
read sos_bench.memory re-run identically in tests/test_verify.py (sos-tour-v1 among its
leaderboards)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sos_bench.baselines.obstacle_avoider import ObstacleAvoider
from sos_bench.datasets import load_recipe
from sos_bench.episodes import read_episodes
from sos_bench.memory import TOUR_VECTORS, EgocentricMemory, Odometry, landmark_vector
from sos_bench.observation import TOUR_KEYS
from sos_bench.sim import EpisodeSim

EPISODE = "small_house_collision:0000"


@pytest.fixture(scope="module")
def tour():
    """(context, episode) of EPISODE of the committed sos-tour-v1 test split."""
    from sos_bench.report.episode_view import load_scene_context

    path = load_recipe("sos-tour-v1").split("test").committed_path
    episodes, metadata = read_episodes(path)
    episode = next(e for e in episodes if e.episode_id == EPISODE)
    return load_scene_context(metadata, episode.scene_id, episodes_path=path), episode


def _start_frame(xy, episode):
    """World floor points [..., 2] in the frame of the episode's start pose."""
    c, s = math.cos(episode.start_yaw), math.sin(episode.start_yaw)
    d = np.asarray(xy)[..., :2] - episode.start_position[:2]
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1)


def test_the_landmark_is_tour_slot_0_else_the_target():
    assert TOUR_VECTORS in TOUR_KEYS
    single = {"target_vector": np.array([3.0, 1.0])}
    assert landmark_vector(single).tolist() == [3.0, 1.0]
    slots = np.zeros((5, 2))
    slots[:2] = [[2.0, -1.0], [4.0, 0.5]]
    tour = {"target_vector": np.array([4.0, 0.5]), TOUR_VECTORS: slots}
    assert landmark_vector(tour).tolist() == [2.0, -1.0]


@pytest.mark.parametrize("mode", ["cs", "ncns"])
def test_odometry_stays_the_true_pose_when_the_current_target_switches(tour, mode):
    """obstacle-avoider drives the episode (noise-free); at every step the odometry (its own,
    and that of an EgocentricMemory fed the same observations, as sos and ddppo's) is the true
    pose in the start frame within 1e-9, and its current target is the one the keys hold."""
    context, episode = tour
    policy = ObstacleAvoider()
    policy.reset(seed=0)
    sim = EpisodeSim(context, episode, mode, depth_resolution=policy.depth_resolution)
    memory = EgocentricMemory()
    odometry = Odometry()
    obs = sim.reset()
    targets = _start_frame(episode.target_positions, episode)
    current, switches, done = sim.current_target, 0, False
    while True:
        odometry.update(obs)
        memory.update(obs)
        truth = _start_frame(sim.pose, episode)
        yaw = math.remainder(sim.pose[2] - episode.start_yaw, math.tau)
        for odo in (odometry, memory.odometry):
            assert np.abs(odo.pose - truth).max() < 1e-9, (sim.steps, odo.pose, truth)
            assert abs(math.remainder(odo.yaw - yaw, math.tau)) < 1e-9
            assert np.abs(odo.target - targets[sim.current_target]).max() < 1e-9
        switches += int(sim.current_target != current)
        current = sim.current_target
        if done:
            break
        action = policy.act(obs)  # its odometry advanced by the same observation
        assert np.abs(policy.pose - truth).max() < 1e-9
        assert np.abs(policy.target - targets[sim.current_target]).max() < 1e-9
        obs, done, _ = sim.step(action)
    assert switches >= 1  # a target was seen and the keys moved on to the next


def test_obstacle_avoider_runs_a_tour_episode_to_its_end(tour):
    from sos_bench.evaluate import run_episode
    from sos_bench.policies import load_policy

    context, episode = tour
    row = run_episode(context, load_policy("obstacle-avoider"), episode, "ncns", 0)
    assert row["outcome"] in ("success", "collision", "timeout")
    assert row["targets_seen"] >= 1 and row["steps"] <= episode.max_steps
