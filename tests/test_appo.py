"""APPO (sos_bench.learn.appo): PPO's update one rollout behind collection. Its schedule is
checked bit for bit against SB3's own collection and FastPPO's own update run in turn by hand
(rollout k+1 acted by the parameters from before update k); with fresh data (one rollout) it is
FastPPO bit for bit; `sos-bench train --algorithm appo` trains, stops on a dead worker with a
checkpoint, resumes, and exports a policy that evaluates."""

import copy
import json
import math
import os
import signal
import time

import pytest
import torch
from click.testing import CliRunner
from stable_baselines3 import PPO
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv
from test_fast_ppo import NoiseEnv

from sos_bench.cli import main
from sos_bench.datasets import load_recipe
from sos_bench.learn.appo import APPO
from sos_bench.learn.fast_ppo import FastPPO
from sos_bench.learn.train import ppo_policy_kwargs

ENVS, N_STEPS, BATCH, EPOCHS = 2, 32, 32, 2
ROLLOUT = ENVS * N_STEPS
TEST_SPLIT = load_recipe("sos-procedural-v1").split("test").committed_path


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _model(cls, memory=False, **kwargs):
    venv = DummyVecEnv([lambda i=i: NoiseEnv(memory, i) for i in range(ENVS)])
    model = cls(
        "MultiInputPolicy",
        venv,
        n_steps=N_STEPS,
        batch_size=BATCH,
        n_epochs=EPOCHS,
        seed=0,
        device="cpu",
        policy_kwargs=ppo_policy_kwargs(),
        **kwargs,
    )
    model.set_logger(configure(None, []))
    return model


def _state(policy):
    return {k: v.clone() for k, v in policy.state_dict().items()}


def _equal(a, b):
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def _one_rollout_behind_by_hand(rollouts, memory):
    """The documented schedule with SB3's collect_rollouts and FastPPO's train, in turn:
    rollout 0 with theta_0; then for each k: rollout k+1 with theta_k (the parameters before
    update k), update k on rollout k from theta_k."""
    ref = _model(FastPPO, memory)
    _, callback = ref._setup_learn(rollouts * ROLLOUT, None)
    callback.on_training_start(locals(), globals())
    learner = ref.policy
    behaviour = copy.deepcopy(learner)
    buffers = [ref.rollout_buffer, copy.deepcopy(ref.rollout_buffer)]

    def collect(buffer):
        ref.policy = behaviour
        ref.collect_rollouts(ref.env, callback, buffer, n_rollout_steps=N_STEPS)
        ref.policy = learner

    collect(buffers[0])
    for k in range(rollouts):
        behaviour.load_state_dict(learner.state_dict())
        if k + 1 < rollouts:
            collect(buffers[(k + 1) % 2])
        ref.rollout_buffer = buffers[k % 2]
        ref.train()
    return _state(learner), ref.policy.optimizer.state_dict(), _state(behaviour)


@pytest.mark.parametrize(
    ("memory", "threaded"),
    [(False, True), (True, False)],
    ids=["no memory, learner thread", "memory, inline"],
)
def test_appo_is_the_one_rollout_behind_schedule_bit_for_bit(memory, threaded, monkeypatch):
    # the learner thread (racing collection) and the inline learner give the same bits
    monkeypatch.setattr(APPO, "threaded", threaded)
    expected, optimizer, behaviour = _one_rollout_behind_by_hand(3, memory)
    model = _model(APPO, memory)
    model.learn(3 * ROLLOUT)
    assert model.num_timesteps == 3 * ROLLOUT and model._n_updates == 3 * EPOCHS
    assert _equal(_state(model.policy), expected)
    assert _equal(_state(model.behaviour), behaviour)  # theta_2: before the last update
    assert not _equal(behaviour, expected)
    ours = model.policy.optimizer.state_dict()["state"]
    assert all(
        torch.equal(ours[i][key], optimizer["state"][i][key]) for i in ours for key in ours[i]
    )
    # and it is not synchronous PPO: the data of updates 1 and 2 was one update stale
    ppo = _model(FastPPO, memory)
    ppo.learn(3 * ROLLOUT)
    assert not _equal(_state(ppo.policy), expected)


def test_with_fresh_data_it_is_fast_ppo_bit_for_bit():
    # one rollout: update 0 on rollout 0, collected by theta_0 (nothing stale yet)
    appo = _model(APPO)  # (each model seeds the global generators: built, then trained)
    appo.learn(ROLLOUT)
    ppo = _model(FastPPO)
    ppo.learn(ROLLOUT)
    assert _equal(_state(appo.policy), _state(ppo.policy))
    assert not _equal(_state(appo.policy), _state(_model(FastPPO).policy))  # it did update


def test_save_waits_for_the_running_update_and_skips_the_behaviour(tmp_path, monkeypatch):
    model = _model(APPO)
    model.learn(ROLLOUT)
    before = _state(model.policy)
    original = APPO._update

    def slow(self, *args):
        time.sleep(0.3)
        return original(self, *args)

    monkeypatch.setattr(APPO, "_update", slow)
    model._start_update(model.rollout_buffer)
    model.save(tmp_path / "step.zip")
    assert model._running is None
    after = _state(model.policy)
    assert not _equal(before, after)
    loaded = PPO.load(tmp_path / "step.zip", device="cpu")
    assert _equal(_state(loaded.policy), after)
    assert not hasattr(loaded, "behaviour") and not hasattr(loaded, "max_action_std")
    resumed = APPO.load(tmp_path / "step.zip", device="cpu")
    assert isinstance(resumed, APPO) and _equal(_state(resumed.policy), after)


def test_a_wait_cut_short_leaves_the_update_to_the_checkpoints_wait(tmp_path, monkeypatch):
    # SIGTERM or Ctrl-C while the main thread waits for the learner: the checkpoint written
    # next must still wait for the update, not save parameters mid-update
    model = _model(APPO)
    model.learn(ROLLOUT)
    original = APPO._update

    def slow(self, *args):
        time.sleep(0.3)
        return original(self, *args)

    monkeypatch.setattr(APPO, "_update", slow)
    model._start_update(model.rollout_buffer)
    thread = model._running.thread

    def interrupted_join(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(thread, "join", interrupted_join)
    with pytest.raises(KeyboardInterrupt):
        model.wait_for_update()
    assert model._running is not None and thread.is_alive()
    monkeypatch.undo()
    model.save(tmp_path / "step.zip")
    assert not thread.is_alive() and model._running is None
    loaded = PPO.load(tmp_path / "step.zip", device="cpu")
    assert _equal(_state(loaded.policy), _state(model.policy))


def test_an_update_that_fails_raises_its_error_in_learn(monkeypatch):
    def fail(self, *args):
        raise RuntimeError("the learner failed")

    monkeypatch.setattr(APPO, "_update", fail)
    with pytest.raises(RuntimeError, match="the learner failed"):
        _model(APPO).learn(2 * ROLLOUT)


def test_the_std_cap_holds_for_every_rollout():
    model = _model(APPO, max_action_std=0.1)  # the initial std is 1
    seen = []
    original = model.collect_rollouts

    def collect(*args, **kwargs):
        seen.append(model.behaviour.log_std.detach().clone())
        return original(*args, **kwargs)

    model.collect_rollouts = collect
    model.learn(3 * ROLLOUT)
    assert len(seen) == 3
    assert all(float(s.max()) <= math.log(0.1) + 1e-6 for s in seen)


TINY = ["--task", "inspection", "--envs", "2", "--depth-size", "36", "--episodes", str(TEST_SPLIT)]


def _train(out, steps, *extra):
    args = ["train", *TINY, "--steps", str(steps), "--out", str(out), *extra]
    return CliRunner().invoke(main, args)


def test_train_appo_stops_on_a_dead_worker_resumes_and_exports_a_policy(tmp_path, monkeypatch):
    original = APPO._start_update

    def start_then_kill_the_worker(model, buffer):
        original(model, buffer)
        if model.num_timesteps <= 512:  # update 0 started: the worker dies in rollout 1
            process = model.env.processes[0]
            os.kill(process.pid, signal.SIGKILL)
            process.join(10)

    monkeypatch.setattr(APPO, "_start_update", start_then_kill_the_worker)
    out = tmp_path / "run"
    appo = ["--algorithm", "appo", "--vec-env", "processes", "--workers", "1"]
    r = _train(out, 1024, *appo)
    assert r.exit_code == 2, r.output  # a SosBenchError: one line
    line = r.output.strip().splitlines()[-1]
    assert "killed by SIGKILL" in line and "--resume" in line, line
    assert "Traceback" not in r.output
    ckpts = sorted((out / "checkpoints").glob("step_*.zip"))
    assert ckpts and int(ckpts[-1].stem.split("_")[1]) >= 512

    monkeypatch.setattr(APPO, "_start_update", original)
    r = _train(out, 1024, "--resume")  # another algorithm: one line, before any work
    assert r.exit_code == 2 and "resume it with --algorithm appo" in r.output, r.output
    r = _train(out, 1024, *appo, "--resume")
    assert r.exit_code == 0, r.output
    config = json.loads((out / "config.json").read_text())
    assert config["algorithm"] == "appo" and config["steps"] == 1024
    ckpts = sorted((out / "checkpoints").glob("step_*.zip"))
    assert int(ckpts[-1].stem.split("_")[1]) >= 1024
    assert (out / "learning_curve.csv").read_text().count("\n") >= 1

    result = tmp_path / "eval.json"
    r = CliRunner().invoke(
        main,
        [
            "evaluate",
            "--policy",
            "sos_bench.baselines.learned:SosPolicy",
            "--policy-arg",
            f"weights={out / 'policy.pt'}",
            "--episodes",
            str(TEST_SPLIT),
            "--workers",
            "1",
            "--quiet",
            "--max-steps",
            "20",
            "--max-episodes-per-scene",
            "1",
            "--out",
            str(result),
        ],
    )
    assert r.exit_code == 0, r.output
    assert json.loads(result.read_text())["episodes"]


def test_update_threads_and_rllib_are_refused_for_appo(tmp_path):
    r = _train(tmp_path / "a", 8, "--algorithm", "appo", "--update-threads", "2")
    assert r.exit_code == 2 and "--update-threads is for --algorithm ppo" in r.output, r.output
    r = _train(tmp_path / "b", 8, "--algorithm", "appo", "--engine", "rllib")
    assert r.exit_code == 2 and "--engine rllib trains PPO" in r.output, r.output
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
