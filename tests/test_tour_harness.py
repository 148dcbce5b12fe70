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
from hand_made import hand_made_episode

from sos_bench import metrics
from sos_bench.batchsim import reset_many, step_many
from sos_bench.context import SceneContext
from sos_bench.episodes.io import read_episodes, write_episodes
from sos_bench.episodes.tour_schema import MAX_TOUR_TARGETS, TourEpisode
from sos_bench.errors import SosBenchError
from sos_bench.evaluate import EvaluationRequest, evaluate, run_episode
from sos_bench.modes import Mode
from sos_bench.observation import (
    HARNESS_KEYS,
    K_MAX,
    TOUR_FIELDS,
    TOUR_KEYS,
    body_frame_normal,
    tour_spec_table,
)
from sos_bench.policies import load_policy
from sos_bench.results import (
    RESULTS_SCHEMA_VERSION,
    ROW_KEYS,
    TOUR_RESULTS_SCHEMA_VERSION,
    TOUR_ROW_KEYS,
    Results,
    ResultsError,
    verify_results,
)
from sos_bench.scenes.analytic import empty_room, room_walls, scene_from_boxes
from sos_bench.sim import S_MAX, EpisodeSim, make_observation
from sos_bench.tour_evaluation import TourOrders, tour_row
from sos_bench.tours import (
    greedy_tour,
    nearest_first_tour,
    ordered_tour,
    shortest_tour_with_subsets,
)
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


def tour_episode(
    context,
    targets,
    *,
    start=START,
    yaw=math.pi,
    max_steps=None,
    eid="tour:0",
    scene_id="empty-room",
):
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
        scene_id=scene_id,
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
    return hand_made_episode(
        start, yaw, target, scene_id="empty-room", episode_id=eid, visible_cell_count=1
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


# ------------------------------------------------------------------------------------ metrics


def test_progress_tour_spl_and_order_regret_by_hand():
    np.testing.assert_array_equal(metrics.progress([0, 1, 3], [2, 2, 3]), [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(
        metrics.tour_spl([True, False, True, True], [4.0, 4.0, 0.0, 4.0], [5.0, 3.0, 7.0, 3.0]),
        [0.8, 0.0, 1.0, 1.0],
    )
    np.testing.assert_array_equal(
        metrics.order_regret([5.0, 4.0, 0.0], [4.0, 4.0, 0.0]), [0.25, 0.0, 0.0]
    )
    with pytest.raises(ValueError, match="seen"):
        metrics.progress([3], [2])
    with pytest.raises(ValueError, match="target_count"):
        metrics.progress([0], [0])


def test_ppl_of_partial_tours_by_hand():
    subsets = [2.0, 3.0, 4.0]  # {T0}: 2 m, {T1}: 3 m, {T0, T1}: 4 m
    assert metrics.seen_tour_length(subsets, [True, False]) == 2.0
    assert metrics.seen_tour_length(subsets, [False, True]) == 3.0
    assert metrics.seen_tour_length(subsets, [True, True]) == 4.0
    assert metrics.seen_tour_length(subsets, [False, False]) == 0.0
    # T1 seen after 6 m: half the targets, at twice their tour's length
    np.testing.assert_array_equal(
        metrics.ppl(
            [0.5, 0.5, 1.0, 0.0, 0.5], [3.0, 3.0, 4.0, 0.0, 0.0], [6.0, 2.0, 5.0, 9.0, 1.0]
        ),
        [0.25, 0.5, 0.8, 0.0, 0.5],
    )
    with pytest.raises(ValueError, match="entries"):
        metrics.seen_tour_length([1.0, 2.0], [True, False])


def tour_rows():
    """Tour rows of two scenes (as evaluation writes them), two of them unsuccessful."""
    rows = []
    for i, (scene, seen, regret) in enumerate(
        [("a", 2, 0.0), ("a", 1, None), ("a", 2, 0.1), ("b", 2, 0.3), ("b", 0, None), ("b", 2, 0)]
    ):
        rows.append(
            {
                "episode_id": f"{scene}:{i}",
                "scene_id": scene,
                "success": seen == 2,
                "spl": 0.5 if seen == 2 else 0.0,
                "soft_spl": None,
                "collisions": i % 2,
                "target_count": 2,
                "targets_seen": seen,
                "progress": seen / 2,
                "tour_spl": 0.5 if seen == 2 else 0.0,
                "ppl": 0.1 * i * seen / 2,
                "order_regret": regret,
            }
        )
    return rows


def test_the_tour_aggregates_have_stratified_bootstrap_intervals():
    rows = tour_rows()
    block = metrics.aggregate(rows, seed=7, n_resamples=500)
    assert list(block) == [*(m.key for m in metrics.TOUR_BLOCK_METRICS), "episodes"]
    assert "soft_spl" not in block and block["episodes"] == 6
    scenes = [r["scene_id"] for r in rows]
    for key in ("progress", "ppl", "tour_spl"):
        values = [r[key] for r in rows]
        mean, low, high = metrics.bootstrap_ci(values, scenes, seed=7, n_resamples=500)
        assert block[key] == {"mean": mean, "ci_low": low, "ci_high": high}
    assert block["progress"]["mean"] == pytest.approx(9 / 12)
    won = [r for r in rows if r["success"]]  # order regret: the successful episodes only
    mean, low, high = metrics.bootstrap_ci(
        [r["order_regret"] for r in won], [r["scene_id"] for r in won], seed=7, n_resamples=500
    )
    assert block["order_regret"] == {"mean": mean, "ci_low": low, "ci_high": high}
    assert mean == pytest.approx(0.1) and low < mean < high
    assert block["sr"]["mean"] == pytest.approx(4 / 6)
    failed = metrics.aggregate([r for r in rows if not r["success"]], seed=7, n_resamples=50)
    assert failed["order_regret"] == {"mean": None, "ci_low": None, "ci_high": None}
    per_scene = metrics.per_scene(rows, seed=7, n_resamples=50)
    assert sorted(per_scene) == ["a", "b"] and per_scene["b"]["episodes"] == 3


def test_a_successful_tour_row_needs_its_order_regret():
    rows = tour_rows()
    rows[0]["order_regret"] = None
    with pytest.raises(ValueError, match="order_regret"):
        metrics.aggregate(rows, seed=0, n_resamples=10)


# ------------------------------------------------------------------------- the order's reference


@pytest.fixture(scope="module")
def corridor():
    """An 8 x 2 m corridor with a 1.2 m wall stub near each end (x = 1 and x = 7, from y = 0):
    a target behind each stub is seen only from beyond it."""
    boxes = [
        *room_walls(0, 0, 8, 2),
        ((0.95, 0.0, 0.0), (1.05, 1.2, 2.5)),
        ((6.95, 0.0, 0.0), (7.05, 1.2, 2.5)),
    ]
    return SceneContext.from_scene(scene_from_boxes("corridor", (-0.1, -0.1), (8.1, 2.1), boxes))


def corridor_tour(corridor, **kw):
    """Behind the left stub (T0, nearer the start) and the right one (T1)."""
    targets = [[0.4, 0.3, 1.0], [7.6, 0.3, 1.0]]
    return tour_episode(corridor, targets, start=(3.025, 1.025), scene_id="corridor", **kw)


def test_order_regret_is_zero_for_the_optimal_order_and_positive_otherwise(corridor):
    episode = corridor_tour(corridor)
    assert episode.tour_order == (0, 1) and episode.tour_length > 6.0
    orders = TourOrders(corridor)
    assert orders.length(episode, (0, 1)) == episode.tour_length  # its own order: no new tour
    assert metrics.order_regret([orders.length(episode, (0, 1))], [episode.tour_length])[0] == 0
    sets = orders._goal_sets(episode)
    start = episode.start_position[:2]
    again = ordered_tour(corridor.grid, start, sets, (0, 1)).length
    assert again == pytest.approx(episode.tour_length, abs=1e-9)
    reverse = ordered_tour(corridor.grid, start, sets, (1, 0)).length
    assert orders.length(episode, (1, 0)) == reverse
    regret = metrics.order_regret([reverse], [episode.tour_length])[0]
    # the detour is twice the start's distance to the right stub less that to the left one
    assert 0.2 < regret < 0.4


# ------------------------------------------------------------------------------ results rows


def run_script(sim, actions):
    sim.reset()
    for action in actions:
        if sim.done:
            break
        sim.step(action)
    return sim


def test_the_row_of_a_tour_seen_by_turning(room, four):
    sim = run_script(EpisodeSim(room, four, "cs", depth_resolution=(8, 8)), [TURN] * 4)
    row = tour_row(sim, four, keep_trajectory=False)
    assert tuple(row) == (*ROW_KEYS, *TOUR_ROW_KEYS)
    assert four.tour_length < 1e-12  # every target is seen from S by turning
    assert row["success"] and row["outcome"] == "success" and row["steps"] == 4
    assert row["soft_spl"] is None and row["spl"] == row["tour_spl"] == 1.0
    assert (row["target_count"], row["targets_seen"], row["progress"]) == (4, 4, 1.0)
    assert row["seen_order"] == [2, 1, 3, 0] and row["first_seen_steps"] == [4, 2, 1, 2]
    assert row["ppl"] == 1.0 and row["order_regret"] == 0.0 and row["max_steps"] == 81
    timed_out = tour_episode(room, TARGETS, max_steps=3)
    sim = run_script(EpisodeSim(room, timed_out, "cs", depth_resolution=(8, 8)), [TURN] * 4)
    row = tour_row(sim, timed_out, keep_trajectory=False)
    assert (row["outcome"], row["targets_seen"], row["progress"]) == ("timeout", 3, 0.75)
    assert row["spl"] == 0.0 and row["ppl"] == 0.75 and row["order_regret"] is None
    assert row["first_seen_steps"] == [-1, 2, 1, 2]


def test_the_ppl_of_a_partial_tour(corridor):
    """Walk left past the left stub (T0 seen), then stop: half the targets, PPL by hand."""
    episode = corridor_tour(corridor, max_steps=30)
    sim = EpisodeSim(corridor, episode, "cs", depth_resolution=(8, 8))
    sim.reset()  # facing -x (yaw pi) from (3.025, 1.025): up to y = 1.625, left to x = 0.6
    run = [[1.0, 0.0, -1.0], [1.0, 0.0, -1.0]]  # face +y
    run += [[0.0, 0.6 / S_MAX, 0.0], [1.0, 0.0, 1.0], [1.0, 0.0, 1.0]]  # 0.6 m up, face -x
    run += [FORWARD] * 6 + [[0.0, 0.325 / S_MAX, 0.0]]  # 2.425 m left, over the stub
    run += [[1.0, 0.0, 1.0]]  # face down-left: T0 at 36 degrees
    for action in run:
        if sim.seen[0]:
            break
        sim.step(action)
    assert sim.seen.tolist() == [True, False]
    while not sim.done:
        sim.step([1.0, 0.0, 0.0])  # turn by 0: stand still until the budget
    row = tour_row(sim, episode, keep_trajectory=False)
    p, l0 = row["path_length"], episode.subset_tour_lengths[0]  # {T0} alone
    assert row["outcome"] == "timeout" and row["progress"] == 0.5 and row["seen_order"] == [0]
    assert 0.0 < l0 < p
    assert row["ppl"] == 0.5 * l0 / p
    assert row["spl"] == 0.0 and row["order_regret"] is None


@pytest.fixture(scope="module")
def tour_file(episode_set, tmp_path_factory):
    """A v3 file of two tours on procedural:3 (targets of generated episodes, start of the
    first), ground truth by sos_bench.tours."""
    source = episode_set(["procedural:3"], 6, seed=5)
    episodes, meta = read_episodes(source)
    context = SceneContext.load("procedural:3")
    tours = []
    for n, (first, last) in enumerate(((0, 3), (3, 5))):
        group = episodes[first:last]
        start = tuple(group[0].start_position[:2])
        tours.append(
            tour_episode(
                context,
                [e.target_position.tolist() for e in group],
                start=start,
                yaw=group[0].start_yaw,
                eid=f"{group[0].scene_id}:tour{n}",
                scene_id=group[0].scene_id,
            )
        )
    path = tmp_path_factory.mktemp("tours") / "tours.parquet"
    write_episodes(path, tours, meta)
    return path


def test_evaluate_runs_a_tour_file_in_every_mode(tour_file, tmp_path):
    out = tmp_path / "random.json"
    request = EvaluationRequest("random", {}, tour_file, tuple(Mode.values()), seed=3)
    results = evaluate(request, out, workers=1, progress=False)
    assert results["results_schema_version"] == TOUR_RESULTS_SCHEMA_VERSION == "2"
    assert RESULTS_SCHEMA_VERSION == "1"
    rows = results["episodes"]
    assert len(rows) == 6 and all(tuple(r) == (*ROW_KEYS, *TOUR_ROW_KEYS) for r in rows)
    episodes, _ = read_episodes(tour_file)
    budgets = {e.episode_id: e.max_steps for e in episodes}
    for row in rows:
        assert row["max_steps"] == budgets[row["episode_id"]] and row["steps"] <= row["max_steps"]
        assert row["target_count"] in (2, 3) and row["soft_spl"] is None
    block = results["modes"]["cs"]
    assert list(block) == [*(m.key for m in metrics.TOUR_BLOCK_METRICS), "episodes"]
    loaded = Results.load(out)
    assert verify_results(loaded.data, str(out))["modes"] == results["modes"]
    edited = dict(loaded.data, episodes=[dict(rows[0], progress=0.9), *rows[1:]])
    with pytest.raises(ResultsError, match="progress"):
        verify_results(edited, "edited")


def test_the_oracle_tour_order_has_no_regret(tour_file):
    """Each episode's own order, run by a scripted privileged follower of tour_path."""
    episodes, meta = read_episodes(tour_file)
    context = SceneContext.load("procedural:3", meta.spec)
    loaded = load_policy("oracle-tour", {})
    for episode in episodes:
        row = run_episode(context, loaded, episode, "cs", 0)
        assert row["success"] and row["targets_seen"] == episode.target_count
        assert row["tour_spl"] == pytest.approx(1.0, abs=1e-6)
        if tuple(row["seen_order"]) == episode.tour_order:
            assert row["order_regret"] == 0.0
        else:  # targets seen on the way sooner than the tour serves them
            assert row["order_regret"] >= -0.01


def test_tours_refuse_the_image_rules(tour_file, tmp_path):
    from sos_bench.conditions import Conditions

    request = EvaluationRequest(
        "random",
        {},
        tour_file,
        ("cs",),
        conditions=Conditions.from_record({"visibility": "depth"}),
    )
    with pytest.raises(SosBenchError, match="geometric visibility rule only"):
        evaluate(request, tmp_path / "r.json", workers=1, progress=False)
