"""The inspection-tour environment (sos/InspectionTour-v1): its reward by hand, the goal of each
target, check_env, the end of an episode when every target is seen, and `train --task tour`."""

import functools
import itertools
import math

import numpy as np
import pytest

from sos_bench.datasets import load_recipe
from sos_bench.learn import rewards

TEST_SPLIT = load_recipe("sos-procedural-v1").split("test").committed_path
"""Scenes and points for the environment's own tests (no policy is measured on them)."""


def make_tour_episode(context, episode_id, start, start_yaw, targets, max_steps=None):
    """A point-target TourEpisode with its ground truth from sos_bench.tours (the test's own
    builder: it needs no tour generator); None when a target is seen from nowhere reachable."""
    from sos_bench.episodes.tour_schema import TourEpisode
    from sos_bench.sim import S_MAX
    from sos_bench.tours import (
        greedy_tour,
        nearest_first_order,
        nearest_first_tour,
        shortest_tour_with_subsets,
    )
    from sos_bench.visibility import candidate_set

    grid, targets = context.grid, np.asarray(targets, float)
    sets = [candidate_set(grid, context.caster, t, context.spec) for t in targets]
    best = shortest_tour_with_subsets(grid, start[:2], sets) if all(g.any() for g in sets) else None
    if best is None:
        return None
    tour, subsets = best
    nearest = nearest_first_tour(grid, start[:2], sets, targets)
    greedy = greedy_tour(grid, start[:2], sets)
    k = len(targets)
    return TourEpisode(
        episode_id=episode_id,
        scene_id=context.scene.scene_id,
        split="custom",
        start_position=np.asarray(start, float),
        start_yaw=float(start_yaw),
        target_positions=targets,
        target_kinds=("point",) * k,
        target_normals=np.zeros((k, 3)),
        euclidean_distances=np.hypot(*(targets[:, :2] - start[:2]).T),
        visible_cell_counts=tuple(int(g.sum()) for g in sets),
        tour_path=tour.points,
        tour_length=tour.length,
        tour_order=tour.order,
        tour_goals=tour.goal_points,
        first_seen_lengths=np.array(tour.first_seen),
        subset_tour_lengths=np.array(subsets),
        nearest_first_order=nearest_first_order(start[:2], targets),
        nearest_first_path=nearest.points,
        nearest_first_length=nearest.length,
        greedy_order=greedy.order,
        greedy_path=greedy.points,
        greedy_length=greedy.length,
        max_steps=max_steps or math.ceil(2 * tour.length / S_MAX) + 20 * k,
        seed=0,
    )


@functools.cache
def tour_source(count=2, budget=None):
    """(tour episodes, metadata): up to ``count`` two-target tours of the first scene of the
    committed procedural-v1 file, each from one episode's start to its target and the next
    episode's, both hidden from the start."""
    from sos_bench.context import SceneContext
    from sos_bench.episodes import read_episodes
    from sos_bench.episodes.resolve import load_episode_scene
    from sos_bench.visibility import observable

    episodes, meta = read_episodes(TEST_SPLIT)
    scene_id = episodes[0].scene_id
    mine = [e for e in episodes if e.scene_id == scene_id]
    context = SceneContext.from_scene(load_episode_scene(meta, scene_id), meta.spec)
    tours = []
    for a, b in itertools.pairwise(mine):
        targets = np.array([a.target_position, b.target_position])
        pose = np.array([[*a.start_position[:2], a.start_yaw]])
        floor = context.grid.floor_height
        if any(observable(context.caster, pose, t, floor, meta.spec)[0] for t in targets):
            continue
        tour = make_tour_episode(
            context, f"{scene_id}:tour-{len(tours)}", a.start_position, a.start_yaw, targets, budget
        )
        if tour is not None:
            tours.append(tour)
        if len(tours) == count:
            break
    assert len(tours) == count
    return tours, meta


def test_the_tour_reward_sums_the_target_terms_over_the_unseen_targets_by_hand():
    # the robot at the origin facing +x, moved 0.35 m along +x from (-0.35, 0); T_0 ahead at
    # (2, 0) with goal (3, 0), T_1 to the left at (0, 2) with goal (0, 3), T_2 behind
    targets = np.array([[2.0, 0.0, 1.0], [0.0, 2.0, 1.0], [-2.0, 0.0, 1.0]])
    goals = np.array([[3.0, 0.0], [0.0, 3.0], [-3.0, 0.0]])
    prev, xy, history = [-0.35, 0.0], [0.0, 0.0], [[-0.35, 0.0], [-0.7, 0.0], [-1.05, 0.0]]
    terms = rewards.tour_reward_terms(prev, xy, 0.0, history, targets, goals, [True, True, True], 0)
    # orient: +0.2 (ahead), 0 (perpendicular), -1 (behind)
    assert terms["orient"] == pytest.approx(0.2 + 0.0 - 1.0)
    # nav: 2.5 x (3.35 - 3), 2.5 x (hypot(0.35, 3) - 3), 2.5 x (2.65 - 3)
    nav = 2.5 * (0.35 + (math.hypot(0.35, 3) - 3) - 0.35)
    assert terms["nav"] == pytest.approx(nav)
    # the target-independent terms once, whatever the number of targets
    assert terms["move"] == 0.0 and terms["exp"] == rewards.STEP_PENALTY
    assert terms["seen"] == 0.0
    # T_2 seen on this step: its terms drop out and the bonus comes once
    terms = rewards.tour_reward_terms(
        prev, xy, 0.0, history, targets, goals, [True, True, False], 1
    )
    assert terms["orient"] == pytest.approx(0.2)
    assert terms["nav"] == pytest.approx(2.5 * (0.35 + math.hypot(0.35, 3) - 3))
    assert terms["seen"] == rewards.TOUR_SEEN_BONUS == 5.0
    # two seen at once: twice the bonus; standing still: the movement penalty, once
    still = rewards.tour_reward_terms(
        xy, xy, 0.0, [xy, xy, xy], targets, goals, [True, False, False], 2
    )
    assert still["seen"] == 10.0 and still["move"] == rewards.MOVE_PENALTY and still["nav"] == 0
    with pytest.raises(ValueError, match="seen_now"):
        rewards.tour_seen_bonus(-1)


def test_one_target_left_is_the_inspection_reward_of_that_target():
    targets, goals = np.array([[2.0, 1.0, 0.5], [5.0, -1.0, 1.0]]), np.array([[1.5, 1], [4, -1]])
    args = ([0.1, 0.2], [0.3, 0.25], 0.4, [[0.1, 0.2], [0.0, 0.2], [0.0, 0.0]])
    tour = rewards.tour_reward_terms(*args, targets, goals, [False, True], 0)
    single = rewards.inspection_reward_terms(*args, targets[1, :2], goals[1])
    assert {k: tour[k] for k in single} == single and tour["seen"] == 0.0


def test_each_target_gets_the_goal_that_serves_it_on_the_tour():
    goals = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    # four targets in the order 2, 0, 3, 1; the second goal serves 0 and 3 at once
    order, first_seen = (2, 0, 3, 1), [2.0, 3.5, 1.0, 2.0]
    out = rewards.tour_target_goals(order, first_seen, goals)
    assert out.tolist() == [[2.0, 0.0], [3.0, 0.0], [1.0, 0.0], [2.0, 0.0]]
    with pytest.raises(ValueError, match="legs"):
        rewards.tour_target_goals(order, first_seen, goals[:2])
    with pytest.raises(ValueError, match="permutation"):
        rewards.tour_target_goals((0, 0, 1, 2), first_seen, goals)


def tour_env(**options):
    import gymnasium as gym

    import sos_bench.learn.envs  # noqa: F401

    options.setdefault("depth_resolution", (16, 16))
    return gym.make("sos/InspectionTour-v1", episodes=tour_source(), **options).unwrapped


def test_check_env_passes_and_the_space_holds_the_tour_slots():
    from gymnasium.utils.env_checker import check_env

    from sos_bench.observation import TOUR_KEYS

    env = tour_env()
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert set(TOUR_KEYS) < set(obs) and obs["targets_mask"].tolist() == [1, 1, 0, 0, 0]
    assert env.observation_space["step"].high[0] == max(e.max_steps for e in tour_source()[0])


def tour_actions(env, episode):
    """Actions (for mode cs) that drive the robot along the episode's tour path, turning in
    place at each goal, read from the running simulator each time one is asked for."""
    sim = env.sim
    for goal in episode.tour_path[1:]:
        for _ in range(200):
            pose = sim.pose
            d = goal - pose[:2]
            if np.hypot(*d) < 1e-6:
                break
            turn = (math.atan2(d[1], d[0]) - pose[2] + math.pi) % (2 * math.pi) - math.pi
            if abs(turn) > 1e-9:
                yield np.array([1.0, 0.0, np.clip(turn / (math.pi / 4), -1, 1)])
            else:
                yield np.array([0.0, min(np.hypot(*d) / 0.35, 1.0), 0.0])
        if any(np.allclose(goal, g) for g in episode.tour_goals):
            yield from [np.array([1.0, 0.0, 1.0])] * 8


def test_rewards_along_the_tour_bonus_once_per_target_and_the_end_when_all_are_seen():
    env = tour_env(mode="cs")
    episode = tour_source()[0][0]
    env.reset(seed=0, options={"episode_id": episode.episode_id})
    goals = rewards.tour_target_goals(
        episode.tour_order, episode.first_seen_lengths, episode.tour_goals
    )
    history = [env.sim.pose[:2].copy()] * 3
    seen_before = np.zeros(2, bool)
    bonuses, seen_steps = 0.0, 0
    for action in tour_actions(env, episode):
        prev = env.sim.pose[:2].copy()
        _, reward, terminated, truncated, info = env.step(action.astype(np.float32))
        seen, pose = env.sim.seen, env.sim.pose
        now = int((seen & ~seen_before).sum())
        terms = info["reward_terms"]
        bonuses += terms["seen"]
        seen_steps += now > 0
        if terminated:
            assert seen.all() and env.sim.outcome == "success" and not truncated
            assert terms == {"terminal": 10.0, "seen": 5.0 * now} and reward == 10 + 5 * now
            break
        assert not seen.all()
        expected = rewards.tour_reward_terms(
            prev, pose[:2], pose[2], np.array(history), episode.target_positions, goals, ~seen, now
        )
        assert terms == pytest.approx(expected) and reward == pytest.approx(sum(expected.values()))
        history = [pose[:2].copy(), *history[:2]]
        seen_before = seen
    else:
        pytest.fail("following the tour did not see every target")
    # once per target, whatever the steps after it; the two targets seen on different steps
    assert bonuses == 2 * rewards.TOUR_SEEN_BONUS and seen_steps == 2


@pytest.fixture(scope="module")
def tour_file(tmp_path_factory):
    """The tours of ``tour_source`` as a v3 episode file."""
    from sos_bench.episodes.io import write_episodes

    tours, meta = tour_source()
    path = tmp_path_factory.mktemp("tours") / "tours.parquet"
    write_episodes(path, tours, meta)
    return path


def test_gym_make_finds_the_tour_environment_in_a_fresh_interpreter(tour_file):
    import subprocess
    import sys

    code = (
        "import gymnasium as gym\n"
        "env = gym.make('sos_bench:sos/InspectionTour-v1', episodes="
        f"{str(tour_file)!r}, depth_resolution=(16, 16))\n"
        "obs, info = env.reset(seed=0)\n"
        "print(obs['targets_mask'].tolist(), info['episode_id'])\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "[1, 1, 0, 0, 0]" in done.stdout and ":tour-" in done.stdout


def test_each_task_refuses_the_other_kind_of_episodes(tour_file):
    import gymnasium as gym

    from sos_bench.errors import DatasetError

    with pytest.raises(DatasetError, match=r"holds tour episodes.*--task tour"):
        gym.make("sos/Inspection-v1", episodes=str(tour_file))
    with pytest.raises(DatasetError, match="needs tour episodes"):
        gym.make("sos/InspectionTour-v1", episodes=str(TEST_SPLIT))


def test_train_task_tour_runs_through_the_cli_and_writes_its_run_folder(tour_file, tmp_path):
    import json

    from click.testing import CliRunner

    from sos_bench.cli import main

    out = tmp_path / "tour-run"
    args = ["train", "--task", "tour", "--steps", "64", "--envs", "1", "--depth-size", "36"]
    result = CliRunner().invoke(main, [*args, "--out", str(out), "--episodes", str(tour_file)])
    assert result.exit_code == 0, result.output
    config = json.loads((out / "config.json").read_text())
    assert config["task"] == "tour" and config["episodes"] == "tours.parquet"
    assert (out / "policy.pt").is_file() and list((out / "checkpoints").glob("step_*.zip"))


def test_batched_stepping_gives_the_tour_env_the_bits_of_dummy_vec_env():
    import dataclasses

    from stable_baselines3.common.vec_env import DummyVecEnv

    from sos_bench.learn.envs import SosEnv
    from sos_bench.learn.vecenv import SosVecEnv

    tours, meta = tour_source()
    short = [dataclasses.replace(t, max_steps=12) for t in tours]  # episodes end and restart

    def factories(n):
        def make(k):
            mode = ("cs", "cns", "ncns")[k % 3]
            return lambda: SosEnv((short, meta), task="tour", mode=mode, depth_resolution=(16, 20))

        return [make(k) for k in range(n)]

    n = 4
    dummy, batched = DummyVecEnv(factories(n)), SosVecEnv(factories(n))
    for venv in (dummy, batched):
        venv.seed(3)

    def same(a, b):
        return a.keys() == b.keys() and all(
            np.asarray(a[k]).tobytes() == np.asarray(b[k]).tobytes() for k in a
        )

    assert same(dummy.reset(), batched.reset())
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(30):
        actions = rng.uniform([0, 0, -1], [1, 1, 1], size=(n, 3)).astype(np.float32)
        (obs_d, rew_d, done_d, info_d), (obs_b, rew_b, done_b, info_b) = (
            dummy.step(actions),
            batched.step(actions),
        )
        assert same(obs_d, obs_b) and rew_d.tobytes() == rew_b.tobytes()
        assert done_d.tolist() == done_b.tolist()
        assert [i["reward_terms"] for i in info_d] == [i["reward_terms"] for i in info_b]
        ends += int(done_d.sum())
    assert ends >= n


def test_tours_drawn_on_the_fly_from_a_split_are_seeded_by_the_env():
    from sos_bench.errors import DatasetError
    from sos_bench.learn.envs import LiveEpisodes, SosEnv

    def make():
        return SosEnv(
            task="tour",
            dataset="sos-procedural-v1",
            split="val",
            targets=(2,),
            depth_resolution=(16, 16),
        )

    env = make()
    obs, info = env.reset(seed=5)
    episode = env.episode
    assert episode.target_count == 2 and ":live-" in info["episode_id"]
    assert obs["targets_mask"].tolist() == [1, 1, 0, 0, 0] and not env.sim.seen.any()
    assert env.sim.max_steps == episode.max_steps <= env.max_steps
    assert env.observation_space.contains(obs)
    again, _ = make().reset(seed=5)
    assert all(np.array_equal(obs[k], again[k]) for k in obs)
    with pytest.raises(DatasetError, match="single-target episodes; the tour task"):
        SosEnv(task="tour", dataset="sos-procedural-v1", split="val")
    with pytest.raises(DatasetError, match="holds tour episodes: draw them with the tour task"):
        SosEnv(task="inspection", dataset="sos-tour-v1", split="val")
    assert LiveEpisodes("sos-tour-v1", "val", tour=True).params.targets == (2, 3, 4, 5)


def test_train_refuses_a_split_of_the_other_kind_before_making_its_run_folder(tmp_path):
    from click.testing import CliRunner

    from sos_bench.cli import main

    for task, dataset, message in [
        ("tour", "sos-procedural-v1", "holds single-target episodes; --task tour needs"),
        ("inspection", "sos-tour-v1", "holds tour episodes: train it with --task tour"),
    ]:
        out = tmp_path / task
        args = ["train", "--task", task, "--steps", "8", "--out", str(out), "--dataset", dataset]
        result = CliRunner().invoke(main, [*args, "--split", "val"])
        assert result.exit_code == 2 and message in result.output, result.output
        assert not out.exists()
