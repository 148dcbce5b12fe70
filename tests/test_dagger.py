"""DAgger (sos_bench.learn.dagger): the expert's labels are the navigation oracle's actions,
the labelled states are the ones visited, the fit reproduces the labels, and a resumed run
writes the same dataset and weights as an uninterrupted one."""

import dataclasses
import json
import shutil

import numpy as np
import pytest
import torch

from sos_bench.baselines.oracles import NavigationOracle
from sos_bench.learn.dagger import (
    DEPTH_LEVELS,
    DaggerConfig,
    DaggerError,
    action_weights,
    collect,
    fit,
    initial_network,
    load_shards,
    make_expert,
    train_dagger,
)
from sos_bench.learn.envs import SosEnv
from sos_bench.learn.expert import ReplanningExpert
from sos_bench.learn.lockstep import start_episodes, step_envs
from sos_bench.learn.network import PolicyNetwork
from sos_bench.modes import Outcome
from sos_bench.policies import PrivilegedInfo


@pytest.fixture(autouse=True)
def _one_torch_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


TINY = DaggerConfig(
    iterations=2,
    steps_per_iteration=12,
    envs=3,
    depth_resolution=(36, 36),
    fit_steps=5,
    batch_size=8,
)


@pytest.fixture(scope="module")
def episodes(episode_set, tmp_path_factory):
    """4 episodes of procedural-v2:5, seed 0 (as `sos-bench generate --scene procedural-v2:5
    --episodes-per-scene 4` draws them; made once per run, tests/conftest.py), as
    episodes.parquet (the name a run's config records)."""
    path = tmp_path_factory.mktemp("dagger") / "episodes.parquet"
    shutil.copyfile(episode_set(["procedural-v2:5"], 4, seed=0), path)
    return path


def pointnav_env(episodes, resolution=(36, 36)):
    return SosEnv(episodes, task="pointnav", mode="cs", depth_resolution=resolution)


def test_the_expert_acts_as_the_oracle_on_the_oracles_own_trajectory(episodes):
    env = pointnav_env(episodes)
    for index in range(env.episode_count):
        start_episodes([env], [index])
        sim = env.current_sim
        expert = ReplanningExpert(sim.context.grid, env.episode, env.target_distance_field)
        oracle = NavigationOracle()
        oracle.reset(seed=0)
        while not sim.done:
            info = PrivilegedInfo(pose=sim.pose, episode=env.episode, grid=sim.context.grid)
            action = oracle.act({"privileged": info})
            np.testing.assert_array_equal(expert.act(sim.pose), action)
            step_envs([env], np.array([action]))
        assert sim.outcome is Outcome.SUCCESS
        assert expert.replans == 0


def test_the_expert_reaches_the_target_from_states_off_the_oracles_path(episodes):
    env = pointnav_env(episodes)
    rng = np.random.default_rng(0)
    for index in range(env.episode_count):
        start_episodes([env], [index])
        sim = env.current_sim
        for _ in range(6):  # wander off first
            step_envs([env], np.array([[rng.random(), rng.random(), rng.uniform(-1, 1)]]))
        expert = make_expert(env, DaggerConfig())
        while not sim.done:
            step_envs([env], np.array([expert.act(sim.pose)]))
        assert sim.outcome is Outcome.SUCCESS, index


def test_collect_labels_every_visited_state_with_the_expert(episodes):
    envs = [pointnav_env(episodes) for _ in range(2)]
    network = initial_network(TINY, 10.0)
    rollouts = collect(envs, network, TINY, 1.0, np.random.default_rng(3), 9)
    arrays = rollouts.arrays
    assert len(arrays["action"]) == 10  # ceil(9 / 2) steps of both envs
    # beta 1: the expert acts, so its episodes replay from the same draws
    again = [pointnav_env(episodes) for _ in range(2)]
    rng = np.random.default_rng(3)
    observations = start_episodes(again, rng.integers(again[0].episode_count, size=2))
    experts = [make_expert(env, TINY) for env in again]
    for step in range(5):
        labels = np.stack([x.act(e.current_sim.pose) for e, x in zip(again, experts, strict=True)])
        for k in range(2):
            row = 2 * step + k
            np.testing.assert_array_equal(arrays["action"][row], labels[k].astype(np.float32))
            depth = np.round(np.clip(observations[k]["depth"] / 10.0, 0, 1) * DEPTH_LEVELS)
            np.testing.assert_array_equal(arrays["depth"][row], depth.astype(np.uint8))
            np.testing.assert_array_equal(
                arrays["target_vector"][row], observations[k]["target_vector"].astype(np.float32)
            )
        rng.random(2)  # the mixture's draw
        observations = step_envs(again, labels)
        assert not any(e.current_sim.done for e in again)


def test_the_fit_reproduces_the_labels_of_a_tiny_dataset():
    rng = np.random.default_rng(0)
    n = 16
    labels = np.zeros((n, 3), np.float32)
    turn = rng.random(n) < 0.5
    labels[turn, 0], labels[turn, 2] = 1.0, rng.uniform(-1, 1, turn.sum())
    labels[~turn, 1] = rng.uniform(0, 1, (~turn).sum())
    data = {
        "depth": rng.integers(0, 256, (n, 36, 36)).astype(np.uint8),
        "target_vector": rng.normal(size=(n, 2)).astype(np.float32),
        "target_angle": rng.uniform(-3, 3, (n, 1)).astype(np.float32),
        "prev_actions": rng.random((n, 3, 3)).astype(np.float32),
        "action": labels,
    }
    network = initial_network(dataclasses.replace(TINY, depth_resolution=(36, 36)), 10.0)
    config = dataclasses.replace(
        TINY, fit_steps=150, batch_size=16, learning_rate=3e-3, masked_loss=True
    )
    loss = fit(network, data, config, torch.Generator().manual_seed(0))
    assert loss < 2e-3
    with torch.no_grad():
        depth = torch.from_numpy(data["depth"]).float() * (10.0 / DEPTH_LEVELS)
        keys = ("target_vector", "target_angle", "prev_actions")
        pred = network(depth, *(torch.from_numpy(data[k]) for k in keys)).numpy()
    weights = action_weights(labels).astype(bool)
    assert np.all((pred[:, 0] > 0.5) == turn)
    assert np.abs(pred - labels)[weights].max() < 0.15
    # the log-stds are those of the residuals where they count
    rms = np.sqrt([((pred - labels)[weights[:, j], j] ** 2).mean() for j in range(3)])
    np.testing.assert_allclose(np.exp(network.log_std.detach().numpy()), rms, rtol=1e-3)


def test_a_resumed_run_writes_the_same_dataset_and_weights(episodes, tmp_path):
    whole, split = tmp_path / "whole", tmp_path / "split"
    train_dagger(whole, episodes, TINY, val_episodes=episodes, progress=False)
    train_dagger(split, episodes, dataclasses.replace(TINY, iterations=1), progress=False)
    with pytest.raises(DaggerError, match="--resume"):
        train_dagger(split, episodes, TINY, progress=False)
    # stopped after iteration 1's files but before its curve row: iteration 1 is redone
    train_dagger(split, episodes, TINY, resume=True, progress=False)
    curve = split / "learning_curve.csv"
    curve.write_text("".join(curve.read_text().splitlines(keepends=True)[:2]))
    train_dagger(split, episodes, TINY, resume=True, progress=False)
    assert len(curve.read_text().splitlines()) == 3
    for i in range(2):
        name = f"iter_{i:03d}.npz"
        assert (whole / "dataset" / name).read_bytes() == (split / "dataset" / name).read_bytes()
        a = PolicyNetwork.load(whole / "policies" / f"iter_{i:03d}.pt").state_dict()
        b = PolicyNetwork.load(split / "policies" / f"iter_{i:03d}.pt").state_dict()
        assert all(torch.equal(a[k], b[k]) for k in a)
    data = load_shards(sorted((whole / "dataset").glob("iter_*.npz")))
    assert len(data["action"]) == 24  # aggregated: both iterations
    assert PolicyNetwork.load(whole / "policy.pt").num_timesteps == 24
    rows = (whole / "learning_curve.csv").read_text().splitlines()
    assert rows[0].startswith("iteration,beta,samples,total_samples") and len(rows) == 3
    assert (whole / "best.pt").is_file()
    config = json.loads((whole / "config.json").read_text())
    assert config["episodes"] == "episodes.parquet" and config["algorithm"] == "dagger"
    assert str(tmp_path) not in (whole / "config.json").read_text()
    from sos_bench.learn.runs import training_summary

    assert training_summary(config, 24).startswith(
        "DAGGER; imitation of the navigation oracle; mode cs; 24 steps; episodes episodes.parquet"
    )


def test_train_command_with_dagger_writes_a_policy_ddppo_loads(episodes, tmp_path):
    from click.testing import CliRunner

    from sos_bench.cli import main

    out = tmp_path / "run"
    result = CliRunner().invoke(  # the command in this process (the training is the property)
        main,
        [
            "train",
            "--task",
            "pointnav",
            "--algorithm",
            "dagger",
            "--mode",
            "cs",
            "--steps",
            "8",
            "--iterations",
            "1",
            "--envs",
            "2",
            "--depth-size",
            "36",
            "--fit-steps",
            "3",
            "--out",
            str(out),
            "--episodes",
            str(episodes),
            "--val-episodes",
            str(episodes),
            "--val-limit",
            "2",
        ],
    )
    assert result.exit_code == 0, (result.output[-2000:], result.exc_info)
    assert "best on val: iteration 0" in result.stdout
    from sos_bench.policies import load_policy

    loaded = load_policy("ddppo", {"weights": str(out / "best.pt")})
    obs = {
        "depth": np.zeros((36, 36), np.float32),
        "target_vector": np.array([1.0, 0.0]),
        "target_angle": 0.0,
        "prev_actions": np.zeros((3, 3)),
        "step": 0,
    }
    loaded.policy.reset(seed=0)
    assert loaded.policy.act(obs).shape == (3,)
    bad = CliRunner().invoke(  # refused before any work
        main,
        [
            "train",
            "--task",
            "inspection",
            "--algorithm",
            "dagger",
            "--steps",
            "8",
            "--out",
            str(tmp_path / "x"),
            "--episodes",
            str(episodes),
        ],
    )
    assert bad.exit_code != 0 and "--task pointnav" in bad.stderr
    assert not (tmp_path / "x").exists()
