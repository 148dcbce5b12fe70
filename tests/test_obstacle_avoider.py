"""The obstacle-avoider baseline: it remembers what it has seen and never steps into it.

A low box (0.4 m, below the camera at 1.25 m) that leaves the view as the robot comes close is
still avoided; on generated apartment episodes it never collides in ncns; its odometry from
the target vector is exact, slides included.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hand_made import hand_made_episode

from sos_bench.context import SceneContext
from sos_bench.episodes.generate import generate_episode_set, scene_jobs
from sos_bench.episodes.sampling import SamplingParameters
from sos_bench.episodes.schema import Episode
from sos_bench.evaluate import EvaluationRequest, evaluate
from sos_bench.policies import load_policy
from sos_bench.scenes.analytic import room_walls, scene_from_boxes
from sos_bench.sim import EpisodeSim
from sos_bench.spec import DEFAULT_SPEC

BOX_X = 4.0  # the low box's near face
BOX_HEIGHT = 0.4
BOX_DEPTH = 0.3


@pytest.fixture(scope="module")
def low_box_room():
    """An 8 x 4 m room cut across by a 0.4 m high, 0.3 m deep box at x in [4, 4.3] and a tall
    panel behind it: a robot that comes from x < 4 loses the whole box from view once it is
    nearer than 1.25 - 0.4 - 0.3 = 0.55 m."""
    boxes = [
        *room_walls(0, 0, 8, 4),
        ((BOX_X, 0, 0), (BOX_X + BOX_DEPTH, 4, BOX_HEIGHT)),
        ((6.0, 1.0, 0), (6.2, 3.0, 2.5)),
    ]
    return SceneContext.from_scene(scene_from_boxes("low-box", (-0.1, -0.1), (8.1, 4.1), boxes))


def episode(start_xy, yaw, target) -> Episode:
    return hand_made_episode(start_xy, yaw, target, scene_id="low-box")


def run(context, ep, policy, mode, steps=60):
    sim = EpisodeSim(context, ep, mode, depth_resolution=policy.depth_resolution)
    policy.reset(seed=0)
    obs, poses = sim.reset(), [sim.pose]
    for _ in range(steps):
        if sim.done:
            break
        obs, _, _ = sim.step(policy.act(obs))
        poses.append(sim.pose)
    return sim, np.array(poses)


def test_a_low_box_that_dropped_below_the_view_stops_a_robot_that_wants_to_go_through(
    low_box_room, monkeypatch
):
    policy = load_policy("obstacle-avoider").policy
    # a goal follower that only ever wants to go straight ahead (+x), into the box
    monkeypatch.setattr(policy, "distance_field", lambda: None)
    ep = episode((1.0, 2.0), 0.0, (7.0, 2.0, 1.0))  # behind the box and the tall panel
    sim, poses = run(low_box_room, ep, policy, "ncns")
    assert sim.outcome is None or sim.outcome.value != "collision"
    closest = BOX_X - poses[:, 0].max()
    # it came so close that the camera no longer sees the box (the lowest ray meets height
    # 0.4 m 0.85 m ahead, beyond the box's far edge) and stopped short of it
    assert closest < DEFAULT_SPEC.camera_height - BOX_HEIGHT - BOX_DEPTH
    assert closest > DEFAULT_SPEC.agent_radius
    assert sim.collisions == 0


def test_without_memory_it_would_have_collided(low_box_room, monkeypatch):
    """The same run with the map forgotten every step: the box is hit (the test above is not
    passing by chance)."""
    policy = load_policy("obstacle-avoider").policy
    monkeypatch.setattr(policy, "distance_field", lambda: None)
    forget = policy.update_map

    def update_map_forgetting(depth):
        policy.occupied[:] = False
        forget(depth)

    monkeypatch.setattr(policy, "update_map", update_map_forgetting)
    sim, _ = run(low_box_room, episode((1.0, 2.0), 0.0, (7.0, 2.0, 1.0)), policy, "ncns")
    assert sim.outcome is not None and sim.outcome.value == "collision"


def test_odometry_from_the_target_vector_is_exact_with_slides(low_box_room):
    policy = load_policy("obstacle-avoider").policy
    # heading into the south wall at 30 degrees: cs slides along it
    ep = episode((1.0, 0.5), -math.pi / 6, (3.0, 3.5, 1.0))
    sim = EpisodeSim(low_box_room, ep, "cs", depth_resolution=policy.depth_resolution)
    policy.reset(seed=0)
    obs = sim.reset()
    policy.act(obs)
    start = np.array(ep.start_position[:2])
    c, s = math.cos(ep.start_yaw), math.sin(ep.start_yaw)
    for action in ([0, 1, 0], [0, 1, 0], [1, 0, 0.5], [0, 1, 0], [1, 0, -1], [0, 1, 0]):
        obs, _, _ = sim.step(np.array(action, float))
        policy.update_pose(obs)
        world = start + np.array([[c, -s], [s, c]]) @ policy.pose
        assert world == pytest.approx(sim.pose[:2], abs=1e-9)
        assert math.remainder(policy.yaw + ep.start_yaw - sim.pose[2], math.tau) == pytest.approx(
            0, abs=1e-9
        )
    assert sim.collisions > 0  # the run did slide


def test_it_never_collides_on_generated_apartment_episodes(tmp_path):
    out = tmp_path / "eps.parquet"
    jobs = scene_jobs(
        ["procedural:1000", "procedural:1001"],
        3,
        seed=7,
        split="custom",
        params=SamplingParameters(),
    )
    generate_episode_set(jobs, out, workers=1, progress=False)
    res = evaluate(
        EvaluationRequest(
            policy="obstacle-avoider", policy_args={}, episodes=out, modes=("ncns", "cs")
        ),
        tmp_path / "r.json",
        workers=1,
        progress=False,
    )
    assert res["modes"]["ncns"]["collisions"]["mean"] == 0
    assert not [r for r in res["episodes"] if r["outcome"] == "collision"]
    # no collision in ncns and none in cs: the same trajectories, the same success
    assert res["modes"]["cs"]["collisions"]["mean"] == 0
    assert res["modes"]["cs"]["sr"] == res["modes"]["ncns"]["sr"]
    assert res["modes"]["ncns"]["sr"]["mean"] >= 0.5
