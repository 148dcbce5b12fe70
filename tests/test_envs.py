"""Gymnasium environments: API conformance, the paper's reward terms, same observations as the
harness, vectorisation, and a tiny PPO run whose export loads with torch alone."""

import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sos_bench.learn.envs  # noqa: F401
from sos_bench.context import SceneContext
from sos_bench.datasets import load_recipe
from sos_bench.episodes import read_episodes
from sos_bench.episodes.resolve import load_episode_scene
from sos_bench.learn import rewards
from sos_bench.policies import LEARNED_ALIASES
from sos_bench.sim import EpisodeSim

REPO = Path(__file__).resolve().parents[1]
TEST_SPLIT = load_recipe("sos-procedural-v1").split("test").committed_path


@pytest.mark.parametrize("env_id", ["sos/Inspection-v1", "sos/PointNav-v1"])
def test_check_env(env_id):
    env = gym.make(env_id, episodes=str(TEST_SPLIT), depth_resolution=(32, 32))
    check_env(env.unwrapped, skip_render_check=True)


def test_reward_terms_by_hand():
    # facing the target: +0.2; facing away: -1; perpendicular: 0
    assert rewards.orientation_reward([0, 0], 0.0, [2, 0]) == pytest.approx(0.2)
    assert rewards.orientation_reward([0, 0], math.pi, [2, 0]) == pytest.approx(-1.0)
    assert rewards.orientation_reward([0, 0], math.pi / 2, [2, 0]) == pytest.approx(0.0, abs=1e-12)
    assert rewards.orientation_reward([0, 0], math.pi / 3, [2, 0]) == pytest.approx(0.2 * 0.5)
    # 0.35 m straight toward G_opt: 2.5 * 0.35; away: the negative
    assert rewards.navigation_reward([0, 0], [0.35, 0], [3, 0]) == pytest.approx(0.875)
    assert rewards.navigation_reward([0.35, 0], [0, 0], [3, 0]) == pytest.approx(-0.875)
    # staying within s_max / 4 = 0.0875 m of the last three positions: -0.5
    assert rewards.movement_penalty([0, 0], [[0, 0], [0.05, 0], [0, 0.08]]) == -0.5
    assert rewards.movement_penalty([0, 0], [[0, 0], [0.05, 0], [0, 0.09]]) == 0.0
    assert rewards.STEP_PENALTY == -0.05
    assert rewards.terminal_reward("success") == 10 and rewards.terminal_reward("timeout") == -10
    assert rewards.terminal_reward("collision") == -10
    assert rewards.pointnav_step_reward(3.0, 2.75) == pytest.approx(4 * 0.25 - 0.04)


def _first_episode():
    episodes, meta = read_episodes(TEST_SPLIT)
    return episodes[0], meta


def test_env_rewards_match_the_terms_along_a_trajectory():
    env = gym.make(
        "sos/Inspection-v1", episodes=str(TEST_SPLIT), depth_resolution=(16, 16), max_steps=6
    ).unwrapped
    ep, _ = _first_episode()
    env.reset(seed=0, options={"episode_id": ep.episode_id})
    positions = [env.sim.pose[:2].copy()] * 3
    actions = [[1, 0, 0.5], [0, 0.5, 0], [0, 0.2, 0], [1, 0, -1], [0, 1, 0], [0, 0.1, 0]]
    for k, a in enumerate(actions):
        prev = env.sim.pose[:2].copy()
        _, reward, terminated, _, _ = env.step(np.array(a, np.float32))
        pose = env.sim.pose
        if terminated:
            assert reward == rewards.terminal_reward(env.sim.outcome)
            assert env.sim.outcome == "timeout" or k < len(actions) - 1
            break
        expected = (
            rewards.orientation_reward(pose[:2], pose[2], ep.target_position[:2])
            + rewards.navigation_reward(prev, pose[:2], ep.inspection_goal[:2])
            + rewards.movement_penalty(pose[:2], np.array(positions[:3]))
            + rewards.STEP_PENALTY
        )
        assert reward == pytest.approx(expected)
        positions = [pose[:2].copy(), *positions[:2]]
    else:
        pytest.fail("the 6-step episode did not end")


def test_collision_ends_the_episode_with_minus_ten():
    env = gym.make(
        "sos/Inspection-v1", episodes=str(TEST_SPLIT), depth_resolution=(16, 16)
    ).unwrapped
    env.reset(seed=3)  # an episode whose start faces a wall in reach (it ends at step 11)
    for step in range(200):
        _, reward, terminated, truncated, _ = env.step(np.array([0, 1, 0], np.float32))
        if terminated or truncated:
            ended_at = step
            break
    assert terminated and not truncated and ended_at < 20
    assert env.sim.outcome == "collision"  # not a success, nor the timeout (also -10)
    assert reward == -10


def test_the_collision_penalty_falls_on_the_steps_a_collision_cut_short_only():
    # the same seeded actions with and without the penalty: the same steps, and the rewards
    # differ by the penalty exactly on the non-terminal steps the simulator reported collided
    ep, _ = _first_episode()
    rng = np.random.default_rng(4)
    actions = [
        np.array([0, 1, 0], np.float32)
        if rng.random() < 0.7
        else np.array([1, 0, rng.uniform(-1, 1)], np.float32)
        for _ in range(100)
    ]
    runs = []
    for penalty in (0.0, 0.3):
        env = gym.make(
            "sos/PointNav-v1",
            episodes=str(TEST_SPLIT),
            depth_resolution=(16, 16),
            mode="cs",
            collision_penalty=penalty,
        ).unwrapped
        env.reset(seed=0, options={"episode_id": ep.episode_id})
        steps = []
        for a in actions:
            _, reward, terminated, truncated, info = env.step(a)
            steps.append((reward, info["collided"], terminated or truncated, info["reward_terms"]))
            if terminated or truncated:
                break
        runs.append(steps)
    free, penalised = runs
    assert len(free) == len(penalised)
    hits = [k for k, (_, collided, done, _) in enumerate(free) if collided and not done]
    assert len(hits) >= 3  # the walk does hit walls, so the test can fail
    for k, ((r0, c0, d0, t0), (r1, c1, d1, t1)) in enumerate(zip(free, penalised, strict=True)):
        assert (c0, d0) == (c1, d1)
        assert "collision" not in t0
        assert r1 == pytest.approx(r0 - (0.3 if k in hits else 0.0), abs=1e-12)
        assert ("collision" in t1) == (not d1)
    with pytest.raises(ValueError, match="collision_penalty"):
        gym.make("sos/PointNav-v1", episodes=str(TEST_SPLIT), collision_penalty=-1.0)


def test_observations_equal_the_harness_for_the_same_episode_and_actions():
    ep, meta = _first_episode()
    env = gym.make(
        "sos/Inspection-v1", episodes=str(TEST_SPLIT), depth_resolution=(24, 32), mode="cs"
    ).unwrapped
    obs_env, _ = env.reset(seed=0, options={"episode_id": ep.episode_id})
    ctx = SceneContext.from_scene(load_episode_scene(meta, ep.scene_id), meta.spec)
    sim = EpisodeSim(ctx, ep, "cs", depth_resolution=(24, 32))
    obs_h = sim.reset()
    rng = np.random.default_rng(0)
    for _ in range(8):
        for key in ("depth", "target_vector", "prev_actions"):
            np.testing.assert_array_equal(obs_env[key], obs_h[key])
        assert obs_env["target_angle"][0] == obs_h["target_angle"]
        assert obs_env["step"][0] == obs_h["step"]
        a = np.array([rng.uniform(), rng.uniform(), rng.uniform(-1, 1)], np.float32)
        obs_env, _, term, _, _ = env.step(a)
        obs_h, done, _ = sim.step(a)
        assert term == done
        if done:
            break


def test_envs_take_the_evaluation_conditions_and_seed_the_noise_from_np_random():
    noisy = dict(visibility="depth5x5", depth_noise="kinect", actuation_noise="locobot")
    env = gym.make(
        "sos/Inspection-v1", episodes=str(TEST_SPLIT), depth_resolution=(32, 32), **noisy
    ).unwrapped
    check_env(env, skip_render_check=True)
    clean = gym.make(
        "sos/Inspection-v1", episodes=str(TEST_SPLIT), depth_resolution=(32, 32)
    ).unwrapped

    def run(e, seed):
        obs, _ = e.reset(seed=seed, options={"episode_index": 3})
        record = [obs]
        for k in range(6):
            obs, *_ = e.step(np.array([0.0, 1.0, 0.0] if k % 2 else [1.0, 0.0, 0.5], np.float32))
            record.append(obs)
        return record, e.sim

    a, sim = run(env, 5)
    b, _ = run(env, 5)
    c, clean_sim = run(clean, 5)
    assert sim.conditions.to_dict() == noisy and sim.visibility.window == 5
    assert clean_sim.conditions.is_default
    for x, y in zip(a, b, strict=True):
        assert all(np.array_equal(x[k], y[k]) for k in x)
    assert not np.array_equal(a[0]["depth"], c[0]["depth"])  # the depth is noisy from reset
    assert not np.array_equal(a[-1]["target_vector"], c[-1]["target_vector"])  # odometry
    with pytest.raises(Exception, match="unknown depth noise model"):
        gym.make("sos/Inspection-v1", episodes=str(TEST_SPLIT), depth_noise="stero")


def test_pointnav_ends_near_the_target():
    ep, _ = _first_episode()
    env = gym.make(
        "sos/PointNav-v1", episodes=str(TEST_SPLIT), depth_resolution=(16, 16), mode="cns"
    ).unwrapped
    env.reset(seed=0, options={"episode_id": ep.episode_id})
    path = np.asarray(ep.navigation_path)
    k, reward, terminated = 1, 0.0, False
    for _ in range(100):
        x, y, yaw = env.sim.pose
        while k < len(path) - 1 and math.hypot(*(path[k] - (x, y))) < 1e-6:
            k += 1
        err = (math.atan2(path[k][1] - y, path[k][0] - x) - yaw + math.pi) % (2 * math.pi) - math.pi
        if abs(err) > 1e-9:
            a = [1, 0, float(np.clip(err / (math.pi / 4), -1, 1))]
        else:
            a = [0, min(math.hypot(*(path[k] - (x, y))), 0.35) / 0.35, 0]
        _, reward, terminated, _, _ = env.step(np.array(a, np.float64))
        if terminated:
            break
    assert terminated and env.sim.outcome == "success" and reward == 10
    assert math.hypot(*(env.sim.pose[:2] - ep.target_position[:2])) <= 0.2 + 1e-9


def test_vectorised_gymnasium_and_sb3_subprocess():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    def make():
        return gym.make(
            "sos_bench.learn.envs:sos/Inspection-v1",
            episodes=str(TEST_SPLIT),
            depth_resolution=(16, 16),
        )

    venv = gym.vector.SyncVectorEnv([make, make])
    obs, _ = venv.reset(seed=0)
    assert obs["depth"].shape == (2, 16, 16)
    obs, r, _, _, _ = venv.step(venv.action_space.sample())
    assert r.shape == (2,)
    venv.close()
    sub = SubprocVecEnv([make, make])
    obs = sub.reset()
    obs, r, _, _ = sub.step(np.array([[1, 0, 1], [0, 0.5, 0]], np.float32))
    assert obs["depth"].shape == (2, 16, 16) and r.shape == (2,)
    sub.close()


def test_tiny_training_run_writes_a_checkpoint_that_loads_with_torch_alone(tmp_path):
    import torch
    from stable_baselines3 import PPO

    from sos_bench.learn.train import latest_checkpoint, train

    out = tmp_path / "run"
    policy_path = train(
        "inspection",
        256,
        2,
        0,
        out,
        episodes=str(TEST_SPLIT),
        depth_resolution=(36, 36),
        n_steps=64,
        batch_size=64,
        n_epochs=1,
        checkpoint_every=128,
    )
    assert policy_path.exists() and (out / "learning_curve.csv").exists()
    import json

    from sos_bench.episodes import file_sha256

    config = json.loads((out / "config.json").read_text())  # portable: no path of this machine
    assert config["episodes"] == TEST_SPLIT.name
    assert config["episodes_sha256"] == file_sha256(TEST_SPLIT)
    assert any((out / "logs").glob("events.out.tfevents*"))
    ckpt = latest_checkpoint(out)
    assert ckpt is not None and ckpt.name == "step_000000256.zip"
    sys.path.insert(0, str(REPO))
    from sos_bench.baselines.learned import LearnedPolicy

    policy = LearnedPolicy(str(policy_path))
    env = gym.make(
        "sos/Inspection-v1", episodes=str(TEST_SPLIT), depth_resolution=(36, 36)
    ).unwrapped
    obs, _ = env.reset(seed=5)
    model = PPO.load(ckpt, device="cpu")
    expected, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(policy.act(obs), expected, atol=1e-5)
    # sampled actions: the Gaussian of SB3's policy, reproducible from the episode seed
    sampled = LearnedPolicy(str(policy_path), deterministic=False)
    draws = []
    for seed in (3, 3, 4):
        sampled.reset(seed=seed)
        draws.append(np.stack([sampled.act(obs) for _ in range(200)]))
    np.testing.assert_array_equal(draws[0], draws[1])
    assert not np.array_equal(draws[0], draws[2])
    # same distribution as SB3's own sampled (and clipped) actions
    ours = draws[0]
    theirs = np.stack([model.predict(obs, deterministic=False)[0] for _ in range(200)])
    for q in (ours, theirs):
        assert q.min(axis=0).tolist() >= [0, 0, -1] and q.max() <= 1
    std = np.exp(model.policy.log_std.detach().numpy())
    tolerance = 5 * std * np.sqrt(2 / 200)
    assert np.all(np.abs(ours.mean(axis=0) - theirs.mean(axis=0)) < tolerance)
    # the export is a network file: its own names, arguments and versions, no SB3 names
    payload = torch.load(policy_path, weights_only=True)
    assert payload["format_version"] == 1 and payload["num_timesteps"] == 256
    assert payload["arguments"]["depth_resolution"] == [36, 36]
    assert not any(
        k.startswith(("features_extractor", "mlp_extractor", "action_net"))
        for k in payload["state_dict"]
    )
    # --resume continues from the checkpoint, and saves where a run never stopped would have
    # (every 192 steps: 384, then the end), not on its first step (128, 256: the first part)
    train(
        "inspection",
        512,
        2,
        0,
        out,
        episodes=str(TEST_SPLIT),
        depth_resolution=(36, 36),
        n_steps=64,
        batch_size=64,
        n_epochs=1,
        checkpoint_every=192,
        resume=True,
    )
    assert latest_checkpoint(out).name == "step_000000512.zip"
    assert sorted(p.name for p in (out / "checkpoints").glob("step_*.zip")) == [
        "step_000000128.zip",
        "step_000000256.zip",
        "step_000000384.zip",
        "step_000000512.zip",
    ]


@pytest.mark.parametrize("alias", LEARNED_ALIASES)
def test_the_shipped_policies_load_and_act(alias):
    from sos_bench.policies import load_policy

    loaded = load_policy(alias)
    assert loaded.depth_resolution == (64, 64) and not loaded.privileged
    assert loaded.policy.num_timesteps >= 100_000
    env = gym.make(
        "sos/Inspection-v1", episodes=str(TEST_SPLIT), depth_resolution=(64, 64)
    ).unwrapped
    obs, _ = env.reset(seed=0)
    action = loaded.policy.act(obs)
    assert action.shape == (3,) and np.all(np.isfinite(action))
    assert 0 <= action[0] <= 1 and 0 <= action[1] <= 1 and -1 <= action[2] <= 1


def test_sigterm_stops_training_with_a_checkpoint_to_resume_from(tmp_path):
    import signal
    import subprocess
    import time

    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "sos_bench.cli",
        "train",
        "--task",
        "inspection",
        "--steps",
        "1000000",
        "--envs",
        "1",
        "--depth-size",
        "36",
        "--out",
        str(out),
        "--episodes",
        str(TEST_SPLIT),
        "--checkpoint-every",
        "1000000",
    ]
    from sos_bench.learn.config import TrainConfig

    # SB3 writes a row of logs/progress.csv after each rollout (before its update): one row is
    # one whole rollout of n_steps of the one env, so the signal comes mid-training
    rollout = TrainConfig(task="inspection", steps=1, episodes=TEST_SPLIT).n_steps
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 300
        progress = out / "logs" / "progress.csv"
        while time.time() < deadline and proc.poll() is None:
            if progress.exists() and len(progress.read_text().splitlines()) >= 2:
                break
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, err[-2000:]
    assert "--resume" in err
    from sos_bench.learn.train import latest_checkpoint

    ckpt = latest_checkpoint(out)
    assert ckpt is not None and int(ckpt.stem.split("_")[1]) >= rollout
    assert (out / "policy.pt").exists()


def test_on_the_fly_episodes_from_a_split():
    split = load_recipe("sos-procedural-v1").split("val")

    def make():
        return gym.make(
            "sos/Inspection-v1",
            dataset="sos-procedural-v1",
            split="val",
            depth_resolution=(16, 16),
        ).unwrapped

    a, b = make(), make()
    check_env(a, skip_render_check=True)
    a.reset(seed=11)
    b.reset(seed=11)
    seen = set()
    for _ in range(4):
        ea, eb = a.episode, b.episode
        assert ea == eb  # same seed, same episodes, ground truth included
        assert (
            ea.split == "val" and ea.scene_id.replace("procedural-", "procedural:") in split.scenes
        )
        assert 3.5 <= ea.euclidean_distance <= 4.5 and 1.1 <= ea.geodesic_ratio <= 1.5
        assert ea.inspection_path_length <= ea.navigation_path_length + 1e-9
        seen.add(ea.episode_id)
        for _ in range(3):
            act = np.array([0.0, 1.0, 0.0], np.float32)
            oa, ra, ta, _, _ = a.step(act)
            ob, rb, tb, _, _ = b.step(act)
            np.testing.assert_array_equal(oa["depth"], ob["depth"])
            assert ra == rb and ta == tb
            if ta:
                break
        a.reset()
        b.reset()
    assert len(seen) == 4
    with pytest.raises(ValueError, match="episode file"):
        a.reset(options={"episode_id": next(iter(seen))})
    with pytest.raises(ValueError, match="not both"):
        gym.make("sos/Inspection-v1", episodes=str(TEST_SPLIT), dataset="sos-procedural-v1")


def test_train_command_draws_episodes_on_the_fly(tmp_path):
    import json

    from click.testing import CliRunner

    from sos_bench.cli import main

    out = tmp_path / "live"
    result = CliRunner().invoke(
        main,
        [
            "train",
            "--task",
            "inspection",
            "--steps",
            "256",
            "--envs",
            "1",
            "--depth-size",
            "36",
            "--out",
            str(out),
            "--dataset",
            "sos-procedural-v1",
            "--split",
            "val",
        ],
    )
    assert result.exit_code == 0, result.output
    assert json.loads((out / "config.json").read_text())["dataset"] == "sos-procedural-v1"
    assert (out / "policy.pt").exists()
    both = CliRunner().invoke(
        main,
        [
            "train",
            "--task",
            "inspection",
            "--steps",
            "256",
            "--out",
            str(out),
            "--dataset",
            "sos-procedural-v1",
            "--episodes",
            str(TEST_SPLIT),
        ],
    )
    assert both.exit_code == 2 and "--episodes FILE" in both.output


def test_learning_curve_picture_with_validation_points(tmp_path):
    from PIL import Image

    from sos_bench.plots import save_learning_curves

    curves = {
        "sos": REPO / "sos_bench/baselines/weights/sos-learning_curve.csv",
        "ddppo": REPO / "sos_bench/baselines/weights/ddppo-learning_curve.csv",
    }
    save_learning_curves(curves, tmp_path / "two.png")
    save_learning_curves(
        curves,
        tmp_path / "three.png",
        validation={"sos": [(10**6, 0.9, 0.6), (5 * 10**5, 0.8, 0.5)]},
    )
    two, three = (
        np.asarray(Image.open(tmp_path / f).convert("RGB")) for f in ("two.png", "three.png")
    )
    assert two.shape[0] == three.shape[0]
    assert three.shape[1] / two.shape[1] == pytest.approx(1.5, rel=0.02)
    assert three.std() > 10  # not a blank image


def test_an_env_needs_an_episode_source_and_never_defaults_to_the_test_split(tmp_path):
    from sos_bench.episodes.generate import generate_episode_set, scene_jobs
    from sos_bench.episodes.sampling import SamplingParameters
    from sos_bench.errors import DatasetError

    with pytest.raises(DatasetError, match="needs an episode source"):
        gym.make("sos/Inspection-v1")
    live = gym.make(
        "sos/Inspection-v1", dataset="sos-procedural-v1", depth_resolution=(16, 16)
    ).unwrapped
    live.reset(seed=3)
    assert live.episode.split == "train"
    assert live.episode.scene_id.replace("procedural-", "procedural:") in (
        load_recipe("sos-procedural-v1").split("train").scenes
    )
    folder = tmp_path / "episodes"  # an episode folder, as generate writes it
    generate_episode_set(
        scene_jobs(["procedural:3000"], 2, 0, "custom", SamplingParameters()),
        folder,
        workers=1,
        progress=False,
    )
    assert folder.is_dir()
    env = gym.make("sos/Inspection-v1", episodes=folder, depth_resolution=(16, 16)).unwrapped
    env.reset(seed=0)
    assert env.episode.split == "custom"


def test_shipped_training_configs_name_no_path_of_the_machine_that_trained():
    import json

    configs = [
        *sorted((REPO / "sos_bench" / "baselines" / "weights").glob("*-config.json")),
        *sorted((REPO / "runs").glob("*/config.json")),
    ]
    assert len(configs) >= 4
    for path in configs:
        for key, value in json.loads(path.read_text()).items():
            assert not (isinstance(value, str) and Path(value).is_absolute()), (path, key)


def test_a_capped_action_std_holds_in_the_rollouts_and_the_exported_policy(tmp_path):
    import json

    import torch
    from stable_baselines3 import PPO

    from sos_bench.learn.train import latest_checkpoint, train

    out = tmp_path / "run"
    cap = 0.2
    train(
        "inspection",
        256,
        2,
        0,
        out,
        episodes=str(TEST_SPLIT),
        depth_resolution=(36, 36),
        n_steps=64,
        batch_size=64,
        n_epochs=1,
        checkpoint_every=10**9,
        max_action_std=cap,
    )
    assert json.loads((out / "config.json").read_text())["max_action_std"] == cap
    # SB3 starts at log std 0 (std 1): the cap took it down before the first rollout, and the
    # updates after it moved it by at most a little (the last update follows the last cap)
    log_std = PPO.load(latest_checkpoint(out), device="cpu").policy.log_std.detach().numpy()
    assert np.all(log_std < np.log(cap) + 0.05), log_std
    exported = torch.load(out / "policy.pt", weights_only=True)["state_dict"]["log_std"].numpy()
    np.testing.assert_allclose(exported, log_std, atol=1e-6)
    penalised = tmp_path / "penalised"
    train(
        "pointnav",
        128,
        2,
        0,
        penalised,
        episodes=str(TEST_SPLIT),
        depth_resolution=(36, 36),
        n_steps=64,
        batch_size=64,
        n_epochs=1,
        checkpoint_every=10**9,
        collision_penalty=0.25,
    )
    assert json.loads((penalised / "config.json").read_text())["collision_penalty"] == 0.25
    # resumed without naming it, the run keeps its own reward
    train(
        "pointnav",
        256,
        2,
        0,
        penalised,
        episodes=str(TEST_SPLIT),
        depth_resolution=(36, 36),
        n_steps=64,
        batch_size=64,
        n_epochs=1,
        checkpoint_every=10**9,
        resume=True,
    )
    assert json.loads((penalised / "config.json").read_text())["collision_penalty"] == 0.25
    assert "collision_penalty" not in json.loads((out / "config.json").read_text())
    with pytest.raises(ValueError, match="max_action_std"):
        train(
            "inspection",
            64,
            1,
            0,
            tmp_path / "bad",
            episodes=str(TEST_SPLIT),
            depth_resolution=(36, 36),
            max_action_std=0.0,
        )


def test_dagger_refuses_an_action_std_cap_in_one_line():
    from click.testing import CliRunner

    from sos_bench.cli import main

    r = CliRunner().invoke(
        main,
        [
            "train",
            "--task",
            "pointnav",
            "--algorithm",
            "dagger",
            "--steps",
            "8",
            "--out",
            "x",
            "--episodes",
            str(TEST_SPLIT),
            "--max-action-std",
            "0.1",
        ],
    )
    assert r.exit_code == 2 and "--max-action-std is for PPO" in r.output
    assert "Traceback" not in r.output
    r = CliRunner().invoke(
        main,
        [
            "train",
            "--task",
            "pointnav",
            "--algorithm",
            "dagger",
            "--steps",
            "8",
            "--out",
            "x",
            "--episodes",
            str(TEST_SPLIT),
            "--collision-penalty",
            "0.2",
        ],
    )
    assert r.exit_code == 2 and "--collision-penalty is for PPO" in r.output
    assert "Traceback" not in r.output
