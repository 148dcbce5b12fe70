"""The harness on tours (issue 29): the simulator's target set, the observation's slots, the tour
metrics and the tour rows of evaluation, on an analytic scene where everything is computed by
hand.

The scene: the empty 4 x 3 m room (navigable [0.1, 3.9] x [0.1, 2.9]). The robot starts at
S = (0.525, 1.525) facing -x and only turns, by -pi/4 a step (yaws 180, 135, 90, 45, 0 degrees);
the camera sees +-45 degrees. Four targets at the camera's height, at bearings from S of
-20 (T0, 1.5 m), 70 (T1, 1.2 m), 100 (T2, 1.3 m) and 60 degrees (T3, 1.4 m): T2 comes into view
at step 1 (yaw 135 sees 90..180), T1 and T3 together at step 2 (yaw 90 sees 45..135), T0 at
step 4 (yaw 0 sees -45..45; yaw 45 sees 0..90, not -20).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sos_bench.batchsim import reset_many, step_many
from sos_bench.context import SceneContext
from sos_bench.episodes.schema import Episode
from sos_bench.episodes.tour_schema import MAX_TOUR_TARGETS, TourEpisode
from sos_bench.modes import Mode
from sos_bench.observation import (
    HARNESS_KEYS,
    K_MAX,
    TOUR_FIELDS,
    TOUR_KEYS,
    body_frame_normal,
    tour_spec_table,
)
from sos_bench.scenes.analytic import empty_room
from sos_bench.sim import S_MAX, EpisodeSim, make_observation
from sos_bench.tours import greedy_tour, nearest_first_tour, shortest_tour_with_subsets
from sos_bench.visibility import candidate_set

SPEC = Path(__file__).resolve().parents[1] / "docs" / "spec.md"
START = (0.525, 1.525)
HEIGHT = 1.25  # the camera's: the vertical field of view plays no part
BEARINGS = ((-20.0, 1.5), (70.0, 1.2), (100.0, 1.3), (60.0, 1.4))
TURN = [1.0, 0.0, -1.0]  # -pi/4
FORWARD = [0.0, 1.0, 0.0]


def at_bearing(degrees: float, distance: float) -> list[float]:
    a = math.radians(degrees)
    return [START[0] + distance * math.cos(a), START[1] + distance * math.sin(a), HEIGHT]


TARGETS = [at_bearing(*b) for b in BEARINGS]


@pytest.fixture(scope="module")
def room():
    return SceneContext.from_scene(empty_room())


def tour_episode(context, targets, *, start=START, yaw=math.pi, max_steps=None, eid="tour:0"):
    """A TourEpisode with its ground truth from sos_bench.tours (as the generator computes it)."""
    grid, floor = context.grid, float(context.grid.floor_height)
    sets = [candidate_set(grid, context.caster, t, context.spec) for t in targets]
    tour, subsets = shortest_tour_with_subsets(grid, start, sets)
    nearest = nearest_first_tour(grid, start, sets, np.asarray(targets))
    (r,), (c,) = grid.world_to_cell(np.asarray(start)[None])
    # every set holding S (the empty room): greedy serves all at S, as the nearest-first tour
    # does (greedy_tour's field would have no cell outside its goals)
    greedy = nearest if all(g[r, c] for g in sets) else greedy_tour(grid, start, sets)
    k = len(targets)
    budget = math.ceil(2.0 * tour.length / S_MAX) + 20 * k if max_steps is None else max_steps
    return TourEpisode(
        episode_id=eid,
        scene_id="empty-room",
        split="test",
        start_position=[start[0], start[1], floor],
        start_yaw=yaw,
        target_positions=targets,
        target_kinds=("point",) * k,
        target_normals=np.zeros((k, 3)),
        euclidean_distances=[math.hypot(t[0] - start[0], t[1] - start[1]) for t in targets],
        visible_cell_counts=[int(g.sum()) for g in sets],
        tour_path=tour.points,
        tour_length=tour.length,
        tour_order=tour.order,
        tour_goals=tour.goal_points,
        first_seen_lengths=tour.first_seen,
        subset_tour_lengths=subsets,
        nearest_first_order=nearest.order,
        nearest_first_path=nearest.points,
        nearest_first_length=nearest.length,
        greedy_order=greedy.order,
        greedy_path=greedy.points,
        greedy_length=greedy.length,
        max_steps=budget,
        seed=0,
    )


def single_episode(target, *, start=START, yaw=math.pi, eid="single:0"):
    x, y = start
    return Episode(
        episode_id=eid,
        scene_id="empty-room",
        split="test",
        start_position=[x, y, 0.0],
        start_yaw=yaw,
        target_position=target,
        euclidean_distance=float(np.hypot(target[0] - x, target[1] - y)),
        geodesic_distance=1.0,
        geodesic_ratio=1.0,
        inspection_goal=[x, y, 0.0],
        inspection_path=[[x, y]],
        inspection_path_length=0.0,
        navigation_path=[[x, y]],
        navigation_path_length=0.0,
        navigation_visible_length=0.0,
        visible_cell_count=1,
        seed=0,
    )


@pytest.fixture(scope="module")
def four(room):
    return tour_episode(room, TARGETS)


# ------------------------------------------------------------------------------------ simulator


def test_targets_are_seen_when_computed_by_hand_and_success_needs_all(room, four):
    sim = EpisodeSim(room, four, "cs", depth_resolution=(8, 8))
    obs = sim.reset()
    assert not sim.done and sim.seen.tolist() == [False] * 4
    assert tuple(obs) == (*HARNESS_KEYS, *TOUR_KEYS)
    seen_after = []
    for _ in range(4):
        _, done, info = sim.step(TURN)
        seen_after.append(sim.seen.tolist())
        assert done == (info["targets_seen"] == 4)
    assert seen_after == [
        [False, False, True, False],
        [False, True, True, True],
        [False, True, True, True],
        [True, True, True, True],
    ]
    assert sim.outcome.value == "success" and sim.steps == 4 and sim.path_length == 0.0
    assert sim.seen_order == (2, 1, 3, 0)  # T1 and T3 at one step: by index
    assert sim.first_seen_steps == (4, 2, 1, 2)


def test_the_newly_seen_targets_of_each_step(room, four):
    sim = EpisodeSim(room, four, "cs", depth_resolution=(8, 8))
    sim.reset()
    assert [sim.step(TURN)[2]["newly_seen"] for _ in range(4)] == [(2,), (1, 3), (), (0,)]


def test_a_tour_times_out_at_its_own_budget_with_the_targets_seen_so_far(room):
    episode = tour_episode(room, TARGETS, max_steps=3)
    sim = EpisodeSim(room, episode, "cs", depth_resolution=(8, 8), max_steps=100)
    assert sim.max_steps == 3  # the caller's max_steps is that of single-target episodes
    sim.reset()
    for _ in range(3):
        sim.step(TURN)
    assert sim.outcome.value == "timeout" and sim.seen.tolist() == [False, True, True, True]


def test_an_ncns_collision_ends_a_tour_and_sees_nothing_at_that_step(room):
    # facing -x at x = 0.525: the wall (x = 0.1) is hit on the second step of 0.35 m
    episode = tour_episode(room, TARGETS)
    sim = EpisodeSim(room, episode, "ncns", depth_resolution=(8, 8))
    sim.reset()
    sim.step(FORWARD)
    _, done, info = sim.step(FORWARD)
    assert done and sim.outcome.value == "collision" and info["targets_seen"] == 0


def test_the_single_target_keys_hold_the_nearest_unseen_target(room, four):
    sim = EpisodeSim(room, four, "cs", depth_resolution=(8, 8))
    obs = sim.reset()
    pose = sim.pose
    # by distance from S: T1 1.2, T2 1.3, T3 1.4, T0 1.5
    expected = make_observation(sim.camera, pose, TARGETS[1], np.zeros((3, 3)), 0)
    np.testing.assert_array_equal(obs["target_vector"], expected["target_vector"])
    assert obs["target_angle"] == expected["target_angle"] and sim.current_target == 1
    currents = []
    for _ in range(3):
        obs, _, _ = sim.step(TURN)
        currents.append(sim.current_target)
        k = sim.current_target
        np.testing.assert_array_equal(obs["target_vector"], obs["targets_vector"][k])
        assert obs["target_angle"] == obs["targets_angle"][k]
    assert currents == [1, 0, 0]  # T2 seen (still T1), then T1 and T3: the last unseen is T0


def test_the_slots_are_padded_and_masked(room, four):
    episode = tour_episode(room, TARGETS[:2])
    sim = EpisodeSim(room, episode, "cs", depth_resolution=(8, 8))
    obs = sim.reset()
    assert K_MAX == MAX_TOUR_TARGETS == 5
    for field in TOUR_FIELDS:
        value = obs[field.key]
        assert value.dtype == np.dtype(field.dtype)
        assert value.shape == field.array_shape((8, 8))
    assert obs["targets_mask"].tolist() == [1, 1, 0, 0, 0]
    assert obs["targets_seen"].tolist() == [0] * 5
    assert not obs["targets_vector"][2:].any() and not obs["targets_angle"][2:].any()
    assert not obs["targets_normal"].any()  # point targets and padding
    for k in range(2):  # each slot is what the single-target keys give for that target
        one = make_observation(sim.camera, sim.pose, TARGETS[k], np.zeros((3, 3)), 0)
        np.testing.assert_array_equal(obs["targets_vector"][k], one["target_vector"])
        assert obs["targets_angle"][k] == one["target_angle"]
    sim.step(TURN)
    obs, _, _ = sim.step(TURN)  # T1 seen
    assert obs["targets_seen"].tolist() == [0, 1, 0, 0, 0]


def test_surface_normals_fill_their_slots(room):
    base = tour_episode(room, TARGETS[:2])
    normal = np.array([0.0, -1.0, 0.0])
    row = base.to_row()
    row["target_kinds"] = ["point", "surface"]
    row["target_normals"] = [[0.0, 0.0, 0.0], normal.tolist()]
    episode = TourEpisode.from_row(row)
    sim = EpisodeSim(room, episode, "cs", depth_resolution=(8, 8))
    obs = sim.reset()
    np.testing.assert_array_equal(obs["targets_normal"][1], body_frame_normal(normal, sim.pose[2]))
    assert not obs["targets_normal"][0].any()


def test_batched_tours_match_one_at_a_time(room, four):
    """A tour, a single-target episode and a tour in another mode, stepped together."""
    episodes = [
        (four, "cs"),
        (single_episode(TARGETS[0]), "cs"),
        (tour_episode(room, TARGETS[1:3], yaw=0.0), "ncns"),
    ]
    actions = [TURN, FORWARD, TURN, TURN, TURN]
    alone = []
    for episode, mode in episodes:
        sim = EpisodeSim(room, episode, mode, depth_resolution=(8, 8))
        record = [sim.reset()]
        for a in actions:
            if sim.done:
                break
            record.append(sim.step(a))
        alone.append((record, sim.seen_order, sim.outcome))
    sims = [EpisodeSim(room, e, m, depth_resolution=(8, 8)) for e, m in episodes]
    records = [[obs] for obs in reset_many(sims)]
    for a in actions:
        live = [k for k, sim in enumerate(sims) if not sim.done]
        if not live:
            break
        results = step_many([sims[k] for k in live], [a] * len(live))
        for k, result in zip(live, results, strict=True):
            records[k].append(result)
    for (record, order, outcome), batch, sim in zip(alone, records, sims, strict=True):
        assert (order, outcome) == (sim.seen_order, sim.outcome)
        assert len(record) == len(batch)
        for a, b in zip(record, batch, strict=True):
            first, second = (a, b) if isinstance(a, dict) else (a[0], b[0])
            assert first.keys() == second.keys()
            for key in first:
                np.testing.assert_array_equal(first[key], second[key])
            if not isinstance(a, dict):
                assert a[1:] == b[1:]


@pytest.mark.parametrize("mode", Mode.values())
def test_a_single_target_episode_runs_as_before(room, mode):
    """An Episode: the observation has exactly the single-target keys, and a tour of that one
    target (same start, target and budget) gives the same observations and outcome bit for bit."""
    rng = np.random.default_rng(3)
    target = [3.2, 0.6, 0.9]
    single = single_episode(target, yaw=2.5)
    tour = tour_episode(room, [target], yaw=2.5, max_steps=40)
    a = EpisodeSim(room, single, mode, depth_resolution=(16, 16), max_steps=40)
    b = EpisodeSim(room, tour, mode, depth_resolution=(16, 16))
    obs_a, obs_b = a.reset(), b.reset()
    assert tuple(obs_a) == HARNESS_KEYS
    while True:
        for key in HARNESS_KEYS:
            np.testing.assert_array_equal(obs_a[key], obs_b[key])
        assert obs_b["targets_mask"].tolist() == [1, 0, 0, 0, 0]
        if a.done or b.done:
            break
        action = rng.uniform([0, 0, -1], [1, 1, 1])
        (obs_a, _, info_a), (obs_b, _, info_b) = a.step(action), b.step(action)
        assert info_a.items() <= info_b.items()
    assert (a.outcome, a.steps, a.path_length) == (b.outcome, b.steps, b.path_length)
    np.testing.assert_array_equal(a.trajectory, b.trajectory)
    assert a.seen_order == b.seen_order and a.first_seen_steps == b.first_seen_steps


def test_the_spec_documents_the_slots():
    assert tour_spec_table() in SPEC.read_text()
