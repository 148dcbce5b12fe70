"""The episode simulator: dynamics, collision modes, success/timeout, observation, errors.

Hand-computed cases on the analytic scenes (empty room: the navigable grid is exactly the
rectangle [0.1, 3.9] x [0.1, 2.9], the 4 x 3 m inner room eroded by the 0.1 m agent radius),
hand-made grids for exact corner hits, and properties on a procedural apartment.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hand_made import hand_made_episode

from sos_bench.context import SceneContext
from sos_bench.episodes.generate import generate_episode_set, scene_jobs
from sos_bench.episodes.io import read_episodes
from sos_bench.episodes.sampling import SamplingParameters
from sos_bench.errors import PolicyError
from sos_bench.freespace import CONTACT_BACKOFF, first_contact, segment_is_free
from sos_bench.grid import Grid
from sos_bench.scenes.analytic import empty_room
from sos_bench.sim import (
    MAX_STEPS,
    PHI_MAX,
    S_MAX,
    CollisionMode,
    EpisodeSim,
    apply_motion,
    clip_action,
    make_observation,
    wrap_angle,
)
from sos_bench.visibility import observable

C45 = math.cos(math.pi / 4)
TOL = 1e-5  # m: the contact back-off is 1e-6 m


@pytest.fixture(scope="module")
def room():
    return SceneContext.from_scene(empty_room())


@pytest.fixture(scope="module")
def apartment():
    return SceneContext.load("procedural:3")


def make_grid(free, resolution=0.05, origin=(0.0, 0.0)) -> Grid:
    free = np.asarray(free, dtype=bool)
    return Grid(
        free=free,
        occupied=~free,
        floor=np.ones_like(free),
        resolution=float(resolution),
        origin=np.asarray(origin, dtype=np.float64),
        floor_height=0.0,
    )


def make_episode(start_xy, yaw, target, scene_id="empty-room", episode_id="empty-room:0000"):
    return hand_made_episode(start_xy, yaw, target, scene_id=scene_id, episode_id=episode_id)


BEHIND = (0.5, 1.5, 1.0)  # a target behind a robot near the east wall that faces east


def move(u2=1.0):
    return [0.0, u2, 0.0]


def turn(u3):
    return [1.0, 0.0, u3]


def test_the_room_grid_is_the_hand_computed_rectangle(room):
    grid = room.grid
    inside = np.array([[0.1001, 1.5], [3.8999, 1.5], [2.0, 0.1001], [2.0, 2.8999]])
    outside = np.array([[0.0999, 1.5], [3.9001, 1.5], [2.0, 0.0999], [2.0, 2.9001]])
    assert grid.is_free(inside).all() and not grid.is_free(outside).any()


# --------------------------------------------------------------------------------------------
# free motion, rotation, clipping


def test_constants_follow_the_paper():
    assert S_MAX == 0.35 and pytest.approx(math.pi / 4) == PHI_MAX and MAX_STEPS == 100
    assert {m.value for m in CollisionMode} == {"cs", "cns", "ncns"}
    assert CollisionMode.parse("CS") is CollisionMode.CS
    with pytest.raises(ValueError, match="collision mode"):
        CollisionMode.parse("slide")


@pytest.mark.parametrize("mode", ["cs", "cns", "ncns"])
def test_free_forward_moves_are_exact(room, mode):
    pose = np.array([1.0, 1.0, 0.3])
    for u2 in (0.2, 0.5, 1.0, 0.0):
        res = apply_motion(room.grid, pose, move(u2), mode)
        s = u2 * S_MAX
        assert res.translation == s and not res.collided
        np.testing.assert_allclose(
            res.pose,
            [pose[0] + s * math.cos(0.3), pose[1] + s * math.sin(0.3), 0.3],
            rtol=0,
            atol=1e-15,
        )
        pose = res.pose


def test_path_length_sums_the_translations_exactly(room):
    sim = EpisodeSim(
        room, make_episode((2.0, 1.5), math.pi, (3.5, 1.5, 1.0)), "cns", depth_resolution=(8, 8)
    )
    sim.reset()
    for u2 in (0.2, 0.5, 1.0):
        _, done, info = sim.step(move(u2))
        assert not done and not info["collided"]
    assert sim.path_length == pytest.approx(0.595, rel=1e-12)
    np.testing.assert_allclose(sim.pose, [2.0 - 0.595, 1.5, -math.pi], atol=1e-12)
    assert sim.collisions == 0 and sim.steps == 3 and sim.outcome is None
    traj = sim.trajectory
    assert traj.shape == (4, 3) and traj.dtype == np.float64
    np.testing.assert_allclose(traj[:, 0], [2.0, 1.93, 1.755, 1.405], atol=1e-12)


def test_rotation_keeps_the_position_and_adds_u3_phi_max(room):
    pose = np.array([1.0, 1.0, 0.5])
    for u3 in (1.0, -0.5, 0.25):
        res = apply_motion(room.grid, pose, turn(u3), "cs")
        assert res.translation == 0.0 and not res.collided
        assert res.pose[:2].tolist() == [1.0, 1.0]
        assert res.pose[2] == pytest.approx(pose[2] + u3 * math.pi / 4, abs=1e-15)
        pose = res.pose


def test_yaw_is_kept_wrapped(room):
    pose = np.array([1.0, 1.0, 0.0])
    yaws = []
    for _ in range(9):
        pose = apply_motion(room.grid, pose, turn(1.0), "cs").pose
        yaws.append(pose[2])
    assert all(-math.pi <= y < math.pi for y in yaws)
    assert yaws[3] == pytest.approx(-math.pi)  # pi wraps to -pi
    assert yaws[-1] == pytest.approx(math.pi / 4)
    assert wrap_angle(math.pi) == -math.pi and wrap_angle(-1e-300) <= 0.0
    below = float(np.nextafter(-math.pi, -math.inf))  # + 2 pi rounds to exactly pi
    assert -math.pi <= wrap_angle(below) < math.pi
    assert wrap_angle(5.0) == pytest.approx(5.0 - 2 * math.pi)
    sim = EpisodeSim(
        room, make_episode((1.0, 1.5), 5.0, (3.5, 1.5, 1.0)), "cs", depth_resolution=(8, 8)
    )
    assert sim.pose[2] == pytest.approx(5.0 - 2 * math.pi)


def test_out_of_range_values_are_clipped(room):
    g, pose = room.grid, np.array([1.0, 1.0, 0.0])
    assert apply_motion(g, pose, [0.0, 2.0, 0.0], "cs").translation == pytest.approx(0.35)
    res = apply_motion(g, pose, [1.0, 0.0, -3.0], "cs")
    assert res.pose[2] == pytest.approx(-math.pi / 4) and res.translation == 0.0
    res = apply_motion(g, pose, [-1.0, 0.5, 0.9], "cs")  # u1 < 0: a move
    assert res.translation == pytest.approx(0.175) and res.pose[2] == 0.0
    res = apply_motion(g, pose, [7.0, 0.5, 0.4], "cs")  # u1 > 1: a rotation
    assert res.translation == 0.0 and res.pose[2] == pytest.approx(0.1 * math.pi)
    assert apply_motion(g, pose, [0.5, -1.0, 0.0], "cs").translation == 0.0  # 0.5 moves
    assert apply_motion(g, pose, [0.5, 0.1, 0.0], "cs").translation == pytest.approx(0.035)
    np.testing.assert_array_equal(clip_action([-2, 3, -4]), [0.0, 1.0, -1.0])
    np.testing.assert_array_equal(clip_action([0.2, 0.3, 0.4]), [0.2, 0.3, 0.4])


# --------------------------------------------------------------------------------------------
# collisions


def test_cns_stops_at_the_contact_point(room):
    res = apply_motion(room.grid, [3.7, 1.5, 0.0], move(), "cns")
    assert res.collided
    np.testing.assert_allclose(res.pose, [3.9, 1.5, 0.0], atol=TOL)
    assert res.pose[0] < 3.9 and res.translation == pytest.approx(0.2, abs=TOL)
    # at 45 degrees: no slide either
    res = apply_motion(room.grid, [3.7, 1.01, math.pi / 4], move(), "cns")
    np.testing.assert_allclose(res.pose[:2], [3.9, 1.21], atol=TOL)
    assert res.translation == pytest.approx(0.2 * math.sqrt(2), abs=TOL)


def test_first_contact_is_the_free_cell_boundary(room):
    t, axis = first_contact(room.grid, [3.7, 1.5], [4.05, 1.5])
    assert axis == 0 and 0.2 - t * 0.35 == pytest.approx(CONTACT_BACKOFF, rel=1e-3)
    t, axis = first_contact(room.grid, [2.0, 2.7], [2.0, 3.05])
    assert axis == 1 and 0.2 - t * 0.35 == pytest.approx(CONTACT_BACKOFF, rel=1e-3)
    t, axis = first_contact(room.grid, [2.0, 2.7], [2.1, 3.05])
    assert axis == 1 and t == pytest.approx(0.2 / 0.35, abs=1e-5)
    assert first_contact(room.grid, [1.0, 1.0], [1.3, 1.2]) == (1.0, None)
    assert first_contact(room.grid, [0.0, 1.0], [0.3, 1.0]) == (0.0, None)  # start not free


@pytest.mark.parametrize("start_y", [1.0, 1.01])  # 1.0: the contact is on a cell seam
def test_cs_slides_along_an_x_wall_for_the_projected_rest(room, start_y):
    res = apply_motion(room.grid, [3.7, start_y, math.pi / 4], move(), "cs")
    to_wall = 0.2 * math.sqrt(2)
    slide = (0.35 - to_wall) * C45
    assert res.collided and len(res.points) == 3
    np.testing.assert_allclose(res.pose, [3.9, start_y + 0.2 + slide, math.pi / 4], atol=TOL)
    assert res.pose[0] < 3.9
    assert res.translation == pytest.approx(to_wall + slide, abs=TOL)


def test_cs_slides_along_a_y_wall(room):
    res = apply_motion(room.grid, [2.0, 2.7, 3 * math.pi / 4], move(), "cs")
    slide = (0.35 - 0.2 * math.sqrt(2)) * C45
    np.testing.assert_allclose(res.pose[:2], [2.0 - 0.2 - slide, 2.9], atol=TOL)
    assert res.pose[1] < 2.9 and res.collided


def test_cs_slide_is_itself_stopped_by_the_next_wall(room):
    # contact with x = 3.9 at y = 2.85; the slide (0.0975 m) meets y = 2.9 after 0.05 m
    res = apply_motion(room.grid, [3.75, 2.7, math.pi / 4], move(), "cs")
    np.testing.assert_allclose(res.pose[:2], [3.9, 2.9], atol=TOL)
    assert res.translation == pytest.approx(0.15 * math.sqrt(2) + 0.05, abs=TOL)


def test_cs_head_on_and_concave_corner_hits_do_not_slide(room):
    res = apply_motion(room.grid, [3.7, 1.5, 0.0], move(), "cs")
    np.testing.assert_allclose(res.pose[:2], [3.9, 1.5], atol=TOL)
    res = apply_motion(room.grid, [3.7, 2.7, math.pi / 4], move(), "cs")  # the room's corner
    np.testing.assert_allclose(res.pose[:2], [3.9, 2.9], atol=TOL)
    assert res.translation == pytest.approx(0.2 * math.sqrt(2), abs=TOL)


def test_exact_convex_corner_hit_slides_along_the_dominant_axis():
    free = np.ones((20, 20), dtype=bool)
    free[[0, -1], :] = free[:, [0, -1]] = False
    free[10, 10] = False  # the cell [0.5, 0.55] x [0.5, 0.55]
    grid = make_grid(free)
    yaw = math.atan2(0.05, 0.1)  # from (0.4, 0.45) exactly into the corner (0.5, 0.5)
    res = apply_motion(grid, [0.4, 0.45, yaw], move(), "cs")
    rest = 0.35 - math.hypot(0.1, 0.05)
    np.testing.assert_allclose(res.pose[:2], [0.5 + rest * math.cos(yaw), 0.5], atol=TOL)
    assert res.pose[1] < 0.5 and res.collided
    # at 45 degrees neither axis is preferred: stop at the corner
    res = apply_motion(grid, [0.45, 0.45, math.pi / 4], move(), "cs")
    np.testing.assert_allclose(res.pose[:2], [0.5, 0.5], atol=TOL)
    assert first_contact(grid, [0.45, 0.45], [0.55, 0.55])[1] is None


def test_ncns_collision_ends_the_episode(room):
    sim = EpisodeSim(room, make_episode((3.7, 1.5), 0.0, BEHIND), "ncns", depth_resolution=(8, 8))
    sim.reset()
    obs, done, info = sim.step(move())
    assert done and info["collided"] and sim.outcome == "collision" and not sim.success
    assert sim.collisions == 1 and sim.steps == 1 and obs["step"] == 1
    np.testing.assert_allclose(sim.pose, [3.9, 1.5, 0.0], atol=TOL)
    assert sim.path_length == pytest.approx(0.2, abs=TOL)
    with pytest.raises(RuntimeError, match="over"):
        sim.step(move())


@pytest.mark.parametrize("mode,yaw", [("cns", 0.0), ("cs", math.pi / 4), ("cs", 0.0)])
def test_every_cut_step_counts_one_collision(room, mode, yaw):
    sim = EpisodeSim(room, make_episode((3.7, 1.0), yaw, BEHIND), mode, depth_resolution=(8, 8))
    sim.reset()
    flags = [sim.step(a)[2]["collided"] for a in (move(), move(), turn(0.0), move(0.5), move())]
    assert flags == [True, True, False, True, True]
    assert sim.collisions == 4 and sim.outcome is None
    if yaw == 0.0:
        assert sim.path_length == pytest.approx(0.2, abs=TOL)  # pressed against the wall
    else:  # sliding north along the wall every step
        assert sim.pose[1] > 1.4 and sim.pose[0] == pytest.approx(3.9, abs=TOL)


@pytest.mark.parametrize("mode", ["cs", "cns", "ncns"])
def test_motion_stays_inside_the_navigable_grid(apartment, mode):
    grid = apartment.grid
    rng = np.random.default_rng(5)
    rows, cols = np.nonzero(grid.islands == 1)
    k = rng.integers(len(rows))
    pose = np.array([*grid.cell_centers(rows[k], cols[k]), rng.uniform(-np.pi, np.pi)])
    collided = slid = 0
    for _ in range(400):
        u = rng.uniform([-0.2, 0.3, -1.0], [0.9, 1.5, 1.0])  # mostly long moves
        res = apply_motion(grid, pose, u, mode)
        pts = res.points
        for a, b in itertools.pairwise(pts):
            assert segment_is_free(grid, a, b)
        assert grid.is_free(res.pose[:2]) and segment_is_free(grid, res.pose[:2], res.pose[:2])
        np.testing.assert_array_equal(pts[-1], res.pose[:2])
        assert res.translation == pytest.approx(
            float(np.hypot(*np.diff(pts, axis=0).T).sum()) if len(pts) > 1 else 0.0, abs=1e-12
        )
        assert -math.pi <= res.pose[2] < math.pi
        collided += res.collided
        slid += len(pts) == 3
        pose = res.pose
    assert collided >= 20
    assert (slid > 0) == (mode == "cs")


def test_first_contact_agrees_with_segment_is_free():
    rng = np.random.default_rng(0)
    free = rng.random((40, 40)) > 0.15
    free[[0, -1], :] = free[:, [0, -1]] = False
    grid = make_grid(free, origin=(0.3, -0.7))
    rows, cols = np.nonzero(free)
    contacts = 0
    for k in range(1500):
        i = rng.integers(len(rows))
        a = grid.cell_centers(rows[i], cols[i]) + rng.uniform(-0.02, 0.02, 2)
        # axis-aligned and diagonal headings are the hard cases of a traversal
        ang = rng.integers(-4, 5) * math.pi / 4 if k % 3 == 0 else rng.uniform(-math.pi, math.pi)
        length = rng.uniform(0.01, 0.35)
        b = a + length * np.array([math.cos(ang), math.sin(ang)])
        t, axis = first_contact(grid, a, b)
        assert 0.0 <= t <= 1.0 and axis in (0, 1, None)
        assert segment_is_free(grid, a, a + t * (b - a))
        if t < 1.0:
            contacts += 1
            longer = min(1.0, t + 2e-6 / length)
            assert not segment_is_free(grid, a, a + longer * (b - a))
        else:
            assert axis is None
    assert contacts > 300


# --------------------------------------------------------------------------------------------
# success and timeout


def test_success_after_one_known_rotation(room):
    # bearing -80 degrees: out of the 90 degree FOV; after -45 degrees it is at -35 degrees
    sim = EpisodeSim(
        room,
        make_episode((1.0, 1.5), math.radians(80), (3.0, 1.5, 1.0)),
        "ncns",
        depth_resolution=(8, 8),
    )
    sim.reset()
    assert sim.outcome is None
    _, done, info = sim.step(turn(-1.0))
    assert done and sim.success and sim.outcome == "success" and info["outcome"] == "success"
    assert sim.steps == 1 and sim.path_length == 0.0 and sim.collisions == 0
    assert sim.pose[2] == pytest.approx(math.radians(35))
    with pytest.raises(RuntimeError):
        sim.step(turn(1.0))


def test_a_target_seen_from_the_start_succeeds_at_step_zero(room):
    sim = EpisodeSim(
        room, make_episode((1.0, 1.5), 0.0, (3.0, 1.5, 1.0)), "cs", depth_resolution=(8, 8)
    )
    obs = sim.reset()
    assert sim.success and sim.steps == 0 and obs["step"] == 0
    with pytest.raises(RuntimeError):
        sim.step(move())
    sim.reset()  # a reset restarts the same episode
    assert sim.success and sim.trajectory.shape == (1, 3)


def test_timeout_after_max_steps(room):
    sim = EpisodeSim(
        room,
        make_episode((1.0, 1.5), math.pi, (3.0, 1.5, 1.0)),
        "cs",
        depth_resolution=(8, 8),
        max_steps=5,
    )
    sim.reset()
    dones = [sim.step(turn(0.0))[1] for _ in range(5)]
    assert dones == [False] * 4 + [True]
    assert sim.outcome == "timeout" and not sim.success and sim.steps == 5
    assert sim.trajectory.shape == (6, 3)
    with pytest.raises(RuntimeError):
        sim.step(turn(0.0))
    with pytest.raises(ValueError, match="max_steps"):
        EpisodeSim(room, make_episode((1.0, 1.5), 0.0, (3.0, 1.5, 1.0)), "cs", max_steps=0)


@pytest.fixture(scope="module")
def project_episodes(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "episodes.parquet"
    jobs = scene_jobs(["procedural:3"], 3, seed=11, split="test", params=SamplingParameters())
    generate_episode_set(jobs, out, workers=1, progress=False)
    episodes, _ = read_episodes(out)
    assert len(episodes) == 3
    return episodes


def test_turning_in_place_never_succeeds_on_project_episodes(apartment, project_episodes):
    for episode in project_episodes:
        start = np.asarray(episode.start_position)
        yaws = np.linspace(-math.pi, math.pi, 72, endpoint=False)
        poses = np.column_stack([np.tile(start[:2], (72, 1)), yaws])
        assert not observable(
            apartment.caster,
            poses,
            episode.target_position,
            apartment.grid.floor_height,
            apartment.spec,
        ).any()
        sim = EpisodeSim(apartment, episode, "ncns", depth_resolution=(4, 4), policy_name="spinner")
        sim.reset()
        done = False
        while not done:
            _, done, _ = sim.step(turn(1.0 if sim.steps % 2 else 0.37))
        assert sim.outcome == "timeout" and sim.steps == MAX_STEPS
        assert sim.path_length == 0.0 and sim.collisions == 0
        np.testing.assert_array_equal(sim.trajectory[:, :2], np.tile(start[:2], (MAX_STEPS + 1, 1)))


def test_an_episode_of_another_scene_or_off_the_grid_is_refused(room):
    with pytest.raises(ValueError, match="scene"):
        EpisodeSim(room, make_episode((1.0, 1.5), 0.0, (3.0, 1.5, 1.0), scene_id="other"), "cs")
    with pytest.raises(ValueError, match="navigable"):
        EpisodeSim(room, make_episode((0.05, 1.5), 0.0, (3.0, 1.5, 1.0)), "cs")


# --------------------------------------------------------------------------------------------
# invalid actions


@pytest.mark.parametrize(
    "bad",
    [
        [math.nan, 0.5, 0.0],
        [0.0, math.inf, 0.0],
        [1.0, 0.0, -math.inf],
        [0.1, 0.2],
        [0.0, 0.1, 0.2, 0.3],
        np.zeros((2, 3)),
        "abc",
        None,
        [],
    ],
)
def test_invalid_actions_raise_policy_error_naming_policy_episode_and_step(room, bad):
    sim = EpisodeSim(
        room,
        make_episode((2.0, 1.5), math.pi, (3.5, 1.5, 1.0), episode_id="empty-room:0007"),
        "cs",
        depth_resolution=(8, 8),
        policy_name="my-policy",
    )
    sim.reset()
    sim.step(move(0.1))
    sim.step(np.array([[1.0], [0.0], [0.5]]))  # any shape with 3 values is accepted
    pose = sim.pose
    with pytest.raises(PolicyError) as info:
        sim.step(bad)
    message = str(info.value)
    assert "my-policy" in message and "empty-room:0007" in message and "step 2" in message
    assert sim.steps == 2 and np.array_equal(sim.pose, pose)  # the state is untouched


def test_apply_motion_refuses_a_non_finite_action(room):
    with pytest.raises(ValueError):
        apply_motion(room.grid, [1.0, 1.0, 0.0], [0.0, math.nan, 0.0], "cs")
    with pytest.raises(ValueError):
        apply_motion(room.grid, [1.0, 1.0, 0.0], [0.0, 1.0], "cs")


# --------------------------------------------------------------------------------------------
# observation


def test_observation_layout_and_values(room):
    # robot at (1, 1) facing +y, target at (3, 1): 2 m to its right
    sim = EpisodeSim(
        room,
        make_episode((1.0, 1.0), math.pi / 2, (3.0, 1.0, 1.0)),
        "cs",
        depth_resolution=(24, 32),
    )
    obs = sim.reset()
    assert set(obs) == {
        "depth",
        "target_vector",
        "target_angle",
        "prev_actions",
        "step",
        "target_normal",
    }
    assert obs["target_normal"].tolist() == [0.0, 0.0, 0.0]  # a point target
    assert obs["depth"].dtype == np.float32 and obs["depth"].shape == (24, 32)
    assert obs["target_vector"].dtype == np.float64 and obs["target_vector"].shape == (2,)
    np.testing.assert_allclose(obs["target_vector"], [0.0, -2.0], atol=1e-12)
    assert isinstance(obs["target_angle"], float)
    assert obs["target_angle"] == pytest.approx(-math.pi / 2)
    assert obs["prev_actions"].dtype == np.float64 and obs["prev_actions"].shape == (3, 3)
    assert not obs["prev_actions"].any() and obs["step"] == 0 and isinstance(obs["step"], int)
    np.testing.assert_array_equal(obs["depth"], room.camera(24, 32).render(sim.pose[None])[0])

    a1, a2, a3, a4 = [-0.5, 0.5, 0.0], [0.9, 2.0, -3.0], [0.2, 0.0, 0.7], [0.7, 0.1, 0.0]
    obs = sim.step(a1)[0]  # moves 0.175 m north
    np.testing.assert_allclose(obs["target_vector"], [-0.175, -2.0], atol=1e-12)
    np.testing.assert_array_equal(obs["prev_actions"], [[0.0, 0.5, 0.0], [0, 0, 0], [0, 0, 0]])
    obs = sim.step(a2)[0]  # turns to yaw pi / 4: the target at -50 degrees, unseen
    assert sim.outcome is None
    for a in (a3, a4):
        obs, _, _ = sim.step(a)
    np.testing.assert_array_equal(
        obs["prev_actions"], [[0.7, 0.1, 0.0], [0.2, 0.0, 0.7], [0.9, 1.0, -1.0]]
    )
    assert obs["step"] == 4
    np.testing.assert_array_equal(obs["depth"], room.camera(24, 32).render(sim.pose[None])[0])
    # the same dict through the pure function
    again = make_observation(room.camera(24, 32), sim.pose, (3.0, 1.0, 1.0), obs["prev_actions"], 4)
    for key in again:  # the pure function has no target_normal (the harness adds it)
        np.testing.assert_array_equal(again[key], obs[key])


def test_target_angle_is_in_minus_pi_pi(room):
    cam = room.camera(4, 4)
    obs = make_observation(cam, [1.0, 1.0, 0.0], [-1.0, 1.0], np.zeros((3, 3)), 0)
    np.testing.assert_allclose(obs["target_vector"], [-2.0, 0.0])
    assert obs["target_angle"] == -math.pi  # straight behind: -pi, never +pi
    obs = make_observation(cam, [1.0, 1.0, math.pi / 4], [2.0, 2.0, 0.7], np.zeros((3, 3)), 3)
    np.testing.assert_allclose(obs["target_vector"], [math.sqrt(2), 0.0], atol=1e-12)
    assert obs["target_angle"] == pytest.approx(0.0, abs=1e-12) and obs["step"] == 3


def test_scene_context_caches_one_camera_per_resolution(room):
    cam = room.camera(16, 24)
    assert room.camera(16, 24) is cam and room.camera(24, 16) is not cam
    assert (cam.height, cam.width) == (16, 24) and cam.caster is room.caster
    assert room.camera().height == 128 and room.camera().width == 128
