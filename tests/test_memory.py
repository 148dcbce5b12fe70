"""The egocentric memory (sos_bench.memory): odometry against the simulator's true pose, the map
against hand-computed cells, and the memory network: saved, loaded, warm-started from a network
without memory (acting exactly as it did), evaluated batched with the per-episode rows."""

import math

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from sos_bench.cli import main
from sos_bench.datasets import load_recipe
from sos_bench.memory import VISIT_CAP, EgocentricMemory, Odometry

TEST_SPLIT = load_recipe("sos-procedural-v1").split("test").committed_path


def _start_frame(pose, episode):
    """The true pose (x, y, yaw) in the frame of the episode's start pose."""
    c, s = math.cos(episode.start_yaw), math.sin(episode.start_yaw)
    d = pose[:2] - episode.start_position[:2]
    yaw = math.remainder(pose[2] - episode.start_yaw, math.tau)
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]]), yaw


@pytest.mark.parametrize("mode", ["cs", "cns"])  # slides and stops change the translation
def test_odometry_is_the_true_pose_in_the_start_frame(mode):
    from sos_bench.learn.envs import SosEnv

    env = SosEnv(TEST_SPLIT, mode=mode, max_steps=80)
    rng = np.random.default_rng(5)
    checked = blocked = 0
    for index in (0, 7, 33):
        env.prepare_reset(seed=0, options={"episode_index": index})
        sim = env.current_sim
        obs = sim.reset()
        odo = Odometry()
        odo.update(obs)
        done = False
        while not done:
            turn = rng.random() < 0.3
            action = np.array([1.0, 0.0, rng.uniform(-1, 1)]) if turn else np.array([0, 1.0, 0])
            before = sim.pose.copy()
            obs, done, _ = sim.step(action)
            blocked += int(not turn and np.hypot(*(sim.pose[:2] - before[:2])) < 0.349)
            odo.update(obs)
            xy, yaw = _start_frame(sim.pose, sim.episode)
            assert np.allclose(odo.pose, xy, atol=1e-9)
            assert abs(math.remainder(odo.yaw - yaw, math.tau)) < 1e-9
            checked += 1
    assert checked > 60 and blocked > 3  # walls met, not only free moves


def test_remembered_cells_are_placed_in_the_body_frame():
    memory = EgocentricMemory(24)
    memory.occupied[memory.world_cells(np.array([[1.0, 0.0]]))] = True  # cell centre (1.05, 0.05)
    view = memory.view()
    # ahead 1.05 m: row floor((3 - 1.05) / 0.25) = 7; left 0.05 m: column floor(2.95 / 0.25) = 11
    assert np.argwhere(view[0]).tolist() == [[7, 11]] and not view[1].any()
    memory.odometry.yaw = math.pi / 2  # the same cell is now 1.05 m to the right, 0.05 m ahead
    assert np.argwhere(memory.view()[0]).tolist() == [[11, 16]]
    memory.odometry.yaw, memory.odometry.pose = 0.0, np.array([5.0, 5.0])
    assert not memory.view()[0].any()  # more than 3 m behind and to the right: out of view


def test_a_wall_ahead_fills_one_row_and_visits_count_up_to_the_cap():
    memory = EgocentricMemory(24)
    obs = {
        "depth": np.full((64, 64), 2.0, np.float32),
        "target_vector": np.array([3.0, 1.0]),
        "prev_actions": np.zeros((3, 3)),
        "step": 0,
    }
    view = memory.update(obs)
    # a wall 2 m ahead, seen across the 90 deg view: its points fall in the 0.1 m world cells
    # centred 2.05 m ahead (row floor((3 - 2.05) / 0.25) = 3) and from 1.95 m left to 1.95 m
    # right (columns 4 to 19)
    assert set(np.argwhere(view[0])[:, 0]) == {3}
    assert sorted(set(np.argwhere(view[0])[:, 1])) == list(range(4, 20))
    assert np.argwhere(view[1]).tolist() == [[11, 11]] and view[1, 11, 11] == 1 / VISIT_CAP
    for step in range(1, 7):  # turning in place: the same cell, visited again
        obs = {**obs, "prev_actions": np.array([[1.0, 0.0, 0.0]] * 3), "step": step}
        view = memory.update(obs)
    assert view[1, 11, 11] == 1.0  # 7 visits, capped at 4
    # nothing beyond sensor range + 1 m is remembered
    far = EgocentricMemory(24).update(
        {**obs, "depth": np.full((64, 64), 6.5, np.float32), "step": 0}
    )
    assert not far[0].any()
    memory.reset()
    assert not memory.view().any()


def _still(step, action):
    """An observation after ``action`` that left the robot where it was (target vector and
    depth unchanged)."""
    return {
        "depth": np.full((64, 64), 9.99, np.float32),
        "target_vector": np.array([3.0, 1.0]),
        "prev_actions": np.array([action] * 3, float),
        "step": step,
    }


def test_a_forward_move_cut_short_marks_a_bump_ahead_and_nothing_else_does():
    memory = EgocentricMemory(24)
    assert memory.update(_still(0, [0, 0, 0])).shape == (3, 24, 24)
    assert not memory.update(_still(1, [1.0, 0.0, 0.0])).any(axis=(1, 2))[2]  # a turn by 0
    assert not memory.update(_still(2, [0.0, 0.1, 0.0]))[2].any()  # 3.5 cm: too short to tell
    view = memory.update(_still(3, [0.0, 1.0, 0.0]))  # 35 cm commanded, 0 made: a bump
    # points 0.15, 0.25 and 0.35 m ahead (radius 0.1 m + 0.05, 0.15, 0.25): world cells
    # centred 0.15, 0.25, 0.35 m ahead, view rows floor((3 - x) / 0.25) = 11, 11, 10; column 11
    assert np.argwhere(view[2]).tolist() == [[10, 11], [11, 11]]
    assert not view[0].any()  # the camera saw nothing: only the bump channel knows
    # a full step (the target 0.35 m closer along the heading) marks nothing new
    moved = {**_still(4, [0.0, 1.0, 0.0]), "target_vector": np.array([2.65, 1.0])}
    assert memory.bumps.sum() == 3
    memory.update(moved)
    assert memory.bumps.sum() == 3
    # the first layout has no bump channel and marks none
    first = EgocentricMemory(24, channels=2)
    first.update(_still(0, [0, 0, 0]))
    assert first.update(_still(1, [0.0, 1.0, 0.0])).shape == (2, 24, 24) and not first.bumps.any()
    with pytest.raises(ValueError, match="channels"):
        EgocentricMemory(24, channels=4)


def test_bumps_are_marked_where_the_simulator_stopped_the_robot():
    from sos_bench.learn.envs import SosEnv

    env = SosEnv(TEST_SPLIT, mode="cns", max_steps=80)  # cns: a blocked move stops dead
    rng = np.random.default_rng(8)
    stops = frees = 0
    for index in (0, 7, 33):
        env.prepare_reset(seed=0, options={"episode_index": index})
        sim = env.current_sim
        memory = EgocentricMemory(24)
        memory.update(sim.reset())
        done = False
        while not done:
            turn = rng.random() < 0.3
            action = np.array([1.0, 0.0, rng.uniform(-1, 1)]) if turn else np.array([0, 1.0, 0])
            before = sim.pose.copy()
            marked = int(memory.bumps.sum())
            obs, done, _ = sim.step(action)
            memory.update(obs)
            moved = np.hypot(*(sim.pose[:2] - before[:2]))
            if turn:
                assert memory.bumps.sum() == marked
            elif moved < 0.5 * 0.35:
                stops += 1
                # the cells 0.15-0.35 m ahead of the true pose (start frame) are bumps
                xy, yaw = _start_frame(sim.pose, sim.episode)
                ahead = xy + np.outer([0.15, 0.25, 0.35], [math.cos(yaw), math.sin(yaw)])
                assert memory.bumps[memory.world_cells(ahead)].all()
            else:
                frees += 1
                assert memory.bumps.sum() == marked
    assert stops > 3 and frees > 10


def test_the_memory_must_have_an_even_side():
    with pytest.raises(ValueError, match="even"):
        EgocentricMemory(5)
    r = CliRunner().invoke(
        main,
        [
            "train",
            "--task",
            "inspection",
            "--steps",
            "8",
            "--envs",
            "1",
            "--out",
            "x",
            "--episodes",
            TEST_SPLIT,
            "--memory",
            "5",
        ],
    )
    assert r.exit_code == 2 and "--memory" in r.output and "even" in r.output


def _memory_inputs(n, cells=24, channels=3):
    g = torch.Generator().manual_seed(2)
    return (
        torch.rand(n, 64, 64, generator=g) * 10,
        torch.randn(n, 2, generator=g),
        torch.rand(n, 1, generator=g),
        torch.rand(n, 3, 3, generator=g),
        (torch.rand(n, channels, cells, cells, generator=g) > 0.8).float(),
    )


def test_a_memory_network_saves_loads_and_forward_each_matches(tmp_path):
    from sos_bench.learn.network import PolicyNetwork

    torch.manual_seed(1)
    net = PolicyNetwork((64, 64), 10.0, memory_cells=24).eval()
    assert net.memory_cells == 24 and net.arguments["memory_cells"] == 24
    net.save(tmp_path / "m.pt")
    loaded = PolicyNetwork.load(tmp_path / "m.pt")
    inputs = _memory_inputs(9)
    with torch.no_grad():
        alone = torch.cat([loaded(*(x[i : i + 1] for x in inputs)) for i in range(9)])
        assert torch.equal(loaded.forward_each(*inputs), alone)
        assert torch.equal(net(*inputs), loaded(*inputs))
        # the memory matters: other memories, other actions
        other = (*inputs[:4], 1 - inputs[4])
        assert not torch.allclose(loaded(*other), loaded(*inputs))
        with pytest.raises(ValueError, match="pass the memory"):
            loaded(*inputs[:4])
    # a network without memory saves no memory arguments (files as before)
    assert "memory_cells" not in PolicyNetwork((64, 64), 10.0).arguments
    # a file from before the bump channel names no channels: it reads the first layout
    from sos_bench.baselines.learned import WEIGHTS_DIR

    payload = torch.load(WEIGHTS_DIR / "ddppo-v3.pt", weights_only=True)
    assert "memory_channels" not in payload["arguments"]
    assert PolicyNetwork.load(WEIGHTS_DIR / "ddppo-v3.pt").memory_channels == 2
    assert PolicyNetwork.load(WEIGHTS_DIR / "ddppo.pt").memory_channels == 3
    assert loaded.memory_channels == 3 and loaded.arguments["memory_channels"] == 3


def test_a_warm_start_into_a_memory_network_acts_as_its_source(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sos_bench.baselines.learned import WEIGHTS_DIR
    from sos_bench.learn.envs import SosEnv
    from sos_bench.learn.network import PolicyNetwork
    from sos_bench.learn.train import policy_network, ppo_policy_kwargs, warm_start

    weights = WEIGHTS_DIR / "sos-v2.pt"  # the paper's reactive network
    venv = DummyVecEnv([lambda: SosEnv(TEST_SPLIT, memory_cells=24)])
    assert venv.observation_space["memory"].shape == (3, 24, 24)
    model = PPO(
        "MultiInputPolicy",
        venv,
        n_steps=16,
        batch_size=16,
        seed=0,
        device="cpu",
        policy_kwargs=ppo_policy_kwargs(),
    )
    warm_start(model, weights)
    grown, source = policy_network(model).eval(), PolicyNetwork.load(weights)
    assert grown.memory_cells == 24
    inputs = _memory_inputs(6)
    with torch.no_grad():
        # zero weights on the memory's features: the same actions up to float rounding (a
        # wider matrix product may sum in another order on some CPUs; wrong weights differ by
        # far more)
        torch.testing.assert_close(grown(*inputs), source(*inputs[:4]), rtol=0, atol=1e-6)
    # a checkpoint (.zip) of a model without memory: the value network grows the same way
    model.save(tmp_path / "plain.zip")  # (this one has memory: refused into a smaller model)
    plain_env = DummyVecEnv([lambda: SosEnv(TEST_SPLIT)])
    plain = PPO(
        "MultiInputPolicy",
        plain_env,
        n_steps=16,
        batch_size=16,
        seed=0,
        device="cpu",
        policy_kwargs=ppo_policy_kwargs(),
    )
    from sos_bench.errors import SosBenchError

    with pytest.raises(SosBenchError, match="cannot warm-start"):
        warm_start(plain, tmp_path / "plain.zip")
    plain.save(tmp_path / "source.zip")
    warm_start(model, tmp_path / "source.zip")
    obs = venv.reset()
    obs["memory"][:] = 1.0
    plain_obs = {k: v for k, v in obs.items() if k != "memory"}
    with torch.no_grad():
        value = model.policy.predict_values(model.policy.obs_to_tensor(obs)[0])
        expected = plain.policy.predict_values(plain.policy.obs_to_tensor(plain_obs)[0])
    torch.testing.assert_close(value, expected, rtol=0, atol=1e-6)


def test_a_learned_policy_with_memory_evaluates_batched_as_per_episode(tmp_path, committed_slice):
    from sos_bench.evaluate import EvaluationRequest, evaluate
    from sos_bench.learn.network import PolicyNetwork

    torch.manual_seed(4)
    PolicyNetwork((64, 64), 10.0, memory_cells=24).save(tmp_path / "m.pt")
    rows = {}
    for size in (5, 1):
        # 2 episodes of each of 3 scenes: a batch holds a scene's two runs at once, each with
        # its own memory (the whole split's first episodes, 1 per scene, made batches of one)
        request = EvaluationRequest(
            policy="sos_bench.baselines.learned:LearnedPolicy",
            policy_args={"weights": str(tmp_path / "m.pt"), "batch_size": size},
            episodes=committed_slice("sos-procedural-v1", scenes=3, per_scene=2),
            modes=("cs",),
            max_steps=30,
        )
        rows[size] = evaluate(request, tmp_path / f"{size}.json", workers=1, progress=False)[
            "episodes"
        ]
    assert rows[5] == rows[1] and len(rows[1]) == 6


def test_train_with_memory_records_it_and_exports_a_memory_network(tmp_path):
    from sos_bench.baselines.learned import WEIGHTS_DIR, LearnedPolicy

    out = tmp_path / "run"
    r = CliRunner().invoke(
        main,
        [
            "train",
            "--task",
            "pointnav",
            "--mode",
            "cs",
            "--steps",
            "8",
            "--envs",
            "2",
            "--out",
            str(out),
            "--episodes",
            TEST_SPLIT,
            "--memory",
            "24",
            "--init",
            str(WEIGHTS_DIR / "ddppo.pt"),
            "--checkpoint-every",
            "1000000",
        ],
    )
    assert r.exit_code == 0, r.output
    import json

    assert json.loads((out / "config.json").read_text())["memory_cells"] == 24
    policy = LearnedPolicy(weights=str(out / "policy.pt"))
    assert policy.network.memory_cells == 24
    # resuming it without --memory is a one-line error that names the flag
    r = CliRunner().invoke(
        main,
        [
            "train",
            "--task",
            "pointnav",
            "--mode",
            "cs",
            "--steps",
            "16",
            "--envs",
            "2",
            "--out",
            str(out),
            "--episodes",
            TEST_SPLIT,
            "--resume",
        ],
    )
    assert r.exit_code != 0 and "resume it with --memory 24" in r.output
    assert "Traceback" not in r.output and len(r.output.strip().splitlines()) == 1


def test_a_run_of_the_first_layout_resumes_in_it_and_warm_starts_a_bump_network(tmp_path):
    import json

    # a checkpoint saved before the bump channel existed loads in its own layout
    from pathlib import Path

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sos_bench.learn.envs import SosEnv
    from sos_bench.learn.network import PolicyNetwork
    from sos_bench.learn.train import (
        latest_checkpoint,
        policy_network,
        ppo_policy_kwargs,
        train,
        warm_start,
    )

    committed = Path(__file__).parents[1] / "runs/ddppo-mem/checkpoints/step_002179072.zip"
    assert PPO.load(committed, device="cpu").observation_space["memory"].shape == (2, 24, 24)
    out = tmp_path / "first"
    options = dict(
        episodes=TEST_SPLIT,
        depth_resolution=(36, 36),
        n_steps=32,
        batch_size=32,
        n_epochs=1,
        checkpoint_every=10**9,
        memory_cells=24,
    )
    train("pointnav", 32, 1, 0, out, memory_channels=2, **options)
    train("pointnav", 64, 1, 0, out, resume=True, **options)  # (the default is 3)
    checkpoint = latest_checkpoint(out)
    assert checkpoint.name == "step_000000064.zip"
    assert PPO.load(checkpoint, device="cpu").observation_space["memory"].shape == (2, 24, 24)
    assert json.loads((out / "config.json").read_text())["memory_channels"] == 2
    # a new run with the bump channel, warm-started from it, acts as it did
    venv = DummyVecEnv([lambda: SosEnv(TEST_SPLIT, depth_resolution=(36, 36), memory_cells=24)])
    model = PPO(
        "MultiInputPolicy",
        venv,
        n_steps=16,
        batch_size=16,
        seed=0,
        device="cpu",
        policy_kwargs=ppo_policy_kwargs(),
    )
    warm_start(model, checkpoint)
    grown, source = policy_network(model).eval(), PolicyNetwork.load(out / "policy.pt")
    assert (grown.memory_channels, source.memory_channels) == (3, 2)
    g = torch.Generator().manual_seed(3)
    inputs = (
        torch.rand(5, 36, 36, generator=g) * 10,
        torch.randn(5, 2, generator=g),
        torch.rand(5, 1, generator=g),
        torch.rand(5, 3, 3, generator=g),
    )
    memory = (torch.rand(5, 3, 24, 24, generator=g) > 0.7).float()
    with torch.no_grad():
        torch.testing.assert_close(
            grown(*inputs, memory), source(*inputs, memory[:, :2]), rtol=0, atol=1e-6
        )
