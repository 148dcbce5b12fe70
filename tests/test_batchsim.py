"""Batched stepping gives the single-episode simulator's numbers bit for bit, in every mode."""

from __future__ import annotations

import numpy as np
import pytest

from sos_bench.baselines.oracles import InspectionOracle
from sos_bench.batchsim import reset_many, step_many
from sos_bench.conditions import Conditions
from sos_bench.datasets import load_recipe
from sos_bench.episodes import read_episodes
from sos_bench.episodes.resolve import load_episode_scene
from sos_bench.policies import PrivilegedInfo
from sos_bench.sim import EpisodeSim, SceneContext

MODES = ("cs", "cns", "ncns")


SCENES = {
    "sos-procedural-v1": ("procedural-3000", "procedural-3001", "procedural-3002"),
    # a mesh, a ROS map and a procedural building, each small (the first three by name were
    # aces, bookstore and csail: 8 s of set-up in the two large maps)
    "sos-surface-v1": ("bookstore_collision", "depot", "procedural-v2-3000"),
}


@pytest.fixture(scope="module", params=sorted(SCENES))
def episodes_and_contexts(request):
    """Point targets, and surface targets (their own success test and observation entry)."""
    episodes, meta = read_episodes(load_recipe(request.param).split("test").committed_path)
    scene_ids = list(SCENES[request.param])
    chosen = [e for s in scene_ids for e in [x for x in episodes if x.scene_id == s][:4]]
    contexts = {
        s: SceneContext.from_scene(load_episode_scene(meta, s), meta.spec) for s in scene_ids
    }
    return chosen, contexts


def _actions(seed: int, n: int = 100) -> np.ndarray:
    """Mostly forward moves (collisions, slides), some turns, some out-of-range values."""
    rng = np.random.default_rng(seed)
    u = rng.uniform([-0.2, 0.2, -1.5], [1.0, 1.5, 1.5], size=(n, 3))
    u[rng.random(n) < 0.6, 0] = 0.0
    return u


def _no_conditions(k: int, m: int) -> Conditions:
    return Conditions()


def _mixed_conditions(k: int, m: int) -> Conditions:
    """Every visibility rule and noise model, mixed within the batch."""
    return Conditions(
        visibility=("geometric", "depth", "depth5x5")[(k + m) % 3],
        depth_noise=("none", "stereo", "kinect")[k % 3],
        actuation_noise=("none", "locobot")[(k + 1) % 2],
    )


def _sims(episodes, contexts, conditions_of=_no_conditions):
    sims, plans = [], []
    for k, ep in enumerate(episodes):
        for m, mode in enumerate(MODES):
            resolution = (64, 64) if (k + m) % 2 else (32, 48)
            success_test = None
            if k % 5 == 4:  # a point-goal success test replaces the visibility rule
                target = np.asarray(ep.target_position[:2], float)
                success_test = lambda pose, t=target: float(np.hypot(*(pose[:2] - t))) <= 1.0  # noqa: E731
            sims.append(
                EpisodeSim(
                    contexts[ep.scene_id],
                    ep,
                    mode,
                    depth_resolution=resolution,
                    max_steps=60,
                    success_test=success_test,
                    conditions=conditions_of(k, m),
                    noise_seed=1000 + k,
                )
            )
            plan = ep
            if ep.is_surface:  # the loose follower below stops short of G's edge
                plan = InspectionOracle()
                plan.reset(seed=0)
            plans.append(_actions(100 * k + m) if k % 3 else plan)
    return sims, plans


def _action(sim: EpisodeSim, plan) -> np.ndarray:
    """The plan's action for the next step; a plan that is an episode: follow its shortest
    inspection path (a function of the pose, so the same in both runs), to reach successes."""
    if isinstance(plan, np.ndarray):
        return plan[sim.steps]
    pose = sim.pose
    if isinstance(plan, InspectionOracle):  # exact: ends on G_opt, at the edge of G, facing T
        return plan.act({"privileged": PrivilegedInfo(sim.pose, sim.episode, sim.context.grid)})
    path = np.asarray(plan.inspection_path, float)
    reached = np.nonzero(np.hypot(*(path - pose[:2]).T) <= 0.05)[0]
    goal = path[min(len(path) - 1, reached.max() + 1 if len(reached) else 1)]
    bearing = np.arctan2(goal[1] - pose[1], goal[0] - pose[0]) - pose[2]
    bearing = (bearing + np.pi) % (2 * np.pi) - np.pi
    if abs(bearing) > 0.05:
        return np.array([1.0, 0.0, np.clip(bearing / (np.pi / 4), -1, 1)])
    return np.array([0.0, min(1.0, float(np.hypot(*(goal - pose[:2]))) / 0.35), 0.0])


def _same_observation(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    assert a["depth"].dtype == b["depth"].dtype and a["depth"].tobytes() == b["depth"].tobytes()
    for key in ("target_vector", "prev_actions", "target_normal"):
        assert a[key].tobytes() == b[key].tobytes()
    assert a["target_angle"] == b["target_angle"] and a["step"] == b["step"]


@pytest.mark.parametrize("conditions_of", [_no_conditions, _mixed_conditions])
def test_batched_stepping_is_bit_identical_to_single_episodes(episodes_and_contexts, conditions_of):
    episodes, contexts = episodes_and_contexts
    single, plans = _sims(episodes, contexts, conditions_of)
    expected = []
    for sim, plan in zip(single, plans, strict=True):
        record = [sim.reset()]
        while not sim.done:
            record.append(sim.step(_action(sim, plan)))
        expected.append((record, sim.trajectory, sim.outcome))

    batch, plans = _sims(episodes, contexts, conditions_of)  # fresh plans: oracles have state
    got = [[obs] for obs in reset_many(batch)]
    running = [k for k, sim in enumerate(batch) if not sim.done]
    while running:
        results = step_many(
            [batch[k] for k in running], np.stack([_action(batch[k], plans[k]) for k in running])
        )
        for k, result in zip(running, results, strict=True):
            got[k].append(result)
        running = [k for k in running if not batch[k].done]

    for k, sim in enumerate(batch):
        record, trajectory, outcome = expected[k]
        assert sim.outcome == outcome
        assert sim.trajectory.tobytes() == trajectory.tobytes()
        assert len(got[k]) == len(record)
        _same_observation(got[k][0], record[0])
        for (obs, done, info), (obs1, done1, info1) in zip(got[k][1:], record[1:], strict=True):
            _same_observation(obs, obs1)
            assert done == done1 and info == info1

    # the comparison covered what it is for: collisions, slides, every outcome
    outcomes = {sim.outcome for sim in batch}
    if any(e.is_surface for e in episodes):  # the surface rule's verdicts, both ways
        assert {"success", "timeout"} <= outcomes
        assert any(sim.outcome == "success" and sim.uses_visibility_rule for sim in batch)
        return  # the motion is the same code as for point targets, covered below
    assert {"success", "collision", "timeout"} <= outcomes
    assert sum(sim.collisions for sim in batch if sim.mode.value == "cs") > 0
    slid = any(
        info["collided"] and info["translation"] > 0
        for k, sim in enumerate(batch)
        if sim.mode.value == "cs"
        for _, _, info in got[k][1:]
    )
    assert slid


def test_step_many_refuses_a_finished_episode_and_a_wrong_count(episodes_and_contexts):
    episodes, contexts = episodes_and_contexts
    sims = [EpisodeSim(contexts[episodes[0].scene_id], episodes[0], "ncns", max_steps=1)]
    reset_many(sims)
    with pytest.raises(ValueError, match="1 episodes but 2 actions"):
        step_many(sims, np.zeros((2, 3)))
    if not sims[0].done:
        step_many(sims, np.array([[1.0, 0.0, 1.0]]))
    with pytest.raises(RuntimeError, match="is over"):
        step_many(sims, np.array([[1.0, 0.0, 1.0]]))


def test_a_pose_shared_by_episodes_is_rendered_once_and_each_gets_its_own_image(
    episodes_and_contexts, monkeypatch
):
    episodes, contexts = episodes_and_contexts
    ep = episodes[0]
    context = contexts[ep.scene_id]

    def sims():
        return [
            EpisodeSim(context, ep, mode, depth_resolution=(64, 64), max_steps=30) for mode in MODES
        ]

    single = sims()
    expected = [[sim.reset()] for sim in single]
    actions = _actions(7, 30)
    for sim, record in zip(single, expected, strict=True):
        for a in actions:
            if sim.done:
                break
            record.append(sim.step(a)[0])

    camera = context.camera(64, 64)
    rendered = []
    real_render = type(camera).render
    monkeypatch.setattr(
        type(camera),
        "render",
        lambda self, poses: rendered.append(len(poses)) or real_render(self, poses),
    )
    batch = sims()
    got = [[obs] for obs in reset_many(batch)]
    assert rendered == [1]  # three episodes at one start pose: one frame
    assert not np.shares_memory(got[0][0]["depth"], got[1][0]["depth"])
    running = [k for k in range(3) if not batch[k].done]
    for a in actions:
        if not running:
            break
        for k, (obs, _, _) in zip(
            running, step_many([batch[k] for k in running], [a] * len(running)), strict=True
        ):
            got[k].append(obs)
        running = [k for k in running if not batch[k].done]
    for k in range(3):
        assert len(got[k]) == len(expected[k])
        for obs, obs1 in zip(got[k], expected[k], strict=True):
            _same_observation(obs, obs1)
    assert sum(rendered) < sum(len(g) for g in got)  # frames were shared
