"""`sos-bench train --engine rllib` (sos_bench/learn/rllib_engine.py): PPO on RLlib env runners
of a local Ray runtime, whose policy.pt evaluates through SosPolicy; an env runner that dies
stops the run with a checkpoint it resumes from; the one-line errors (issue 30).

The test extra installs ray[rllib]: without it these tests fail, never skip."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import torch
from click.testing import CliRunner

from sos_bench.cli import main
from sos_bench.datasets import load_recipe
from sos_bench.episodes.io import read_episodes, write_episodes
from sos_bench.errors import SosBenchError
from sos_bench.executors import RunLock, RunLockedError
from sos_bench.learn import rllib_engine
from sos_bench.learn.config import TrainConfig
from sos_bench.learn.network import PolicyNetwork

TEST_SPLIT = load_recipe("sos-procedural-v1").split("test").committed_path


@pytest.fixture(scope="module")
def few_episodes(tmp_path_factory):
    """Four episodes of one scene (one scene for each env runner to build)."""
    episodes, meta = read_episodes(TEST_SPLIT)
    scene = episodes[0].scene_id
    path = tmp_path_factory.mktemp("episodes") / "few.parquet"
    write_episodes(path, [e for e in episodes if e.scene_id == scene][:4], meta)
    return path


def tiny(episodes, steps, **options):
    """A run of a few iterations: 2 envs, rollouts of 64 steps, 36 x 36 depth."""
    options = {
        "envs": 2,
        "seed": 3,
        "episodes": str(episodes),
        "depth_resolution": (36, 36),
        "n_steps": 64,
        "batch_size": 64,
        "n_epochs": 2,
        "checkpoint_every": 10**6,
        "ceilings": None,
        **options,
    }
    return TrainConfig("inspection", steps, **options)


def cli(*args):
    return CliRunner().invoke(main, ["train", *args])


def train_args(episodes, out):
    return [
        *("--task", "inspection", "--steps", "64", "--envs", "2", "--depth-size", "36"),
        *("--episodes", str(episodes), "--out", str(out)),
    ]


def test_help_documents_the_engine_options():
    r = cli("--help")
    assert r.exit_code == 0
    text = "".join(r.output.split())  # the help wraps at spaces and hyphens
    for words in (
        "--engine [sb3|rllib]",
        "--env-runners INTEGER RANGE",
        "--ray-address ADDRESS",
        "$RAY_ADDRESS",
        'pip install "sos-bench[rllib]"',
    ):
        assert "".join(words.split()) in text


def test_importing_sos_bench_and_the_engine_does_not_import_ray():
    code = (
        "import sys, sos_bench, sos_bench.cli, sos_bench.learn.rllib_engine; "
        "print('ray' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_a_missing_extra_is_one_line_naming_it(monkeypatch, tmp_path, few_episodes):
    monkeypatch.setitem(sys.modules, "ray.rllib.algorithms.ppo", None)  # import -> ImportError
    out = tmp_path / "run"
    r = cli(*train_args(few_episodes, out), "--engine", "rllib")
    assert r.exit_code == 2, r.output
    assert 'pip install "sos-bench[rllib]"' in r.output
    assert "Traceback" not in r.output and len(r.output.strip().splitlines()) == 1
    assert not (out / "config.json").exists()


def test_options_of_the_other_engine_are_refused(tmp_path, few_episodes):
    out = tmp_path / "run"
    r = cli(*train_args(few_episodes, out), "--env-runners", "1")
    assert r.exit_code == 2 and "need --engine rllib" in r.output
    r = cli(*train_args(few_episodes, out), "--engine", "rllib", "--vec-env", "dummy")
    assert (
        r.exit_code == 2
        and "--vec-env, --workers and --subprocess are for --engine sb3" in r.output
    )
    checkpoint = tmp_path / "step_000000064.zip"
    checkpoint.write_bytes(b"PK")
    r = cli(*train_args(few_episodes, out), "--engine", "rllib", "--init", str(checkpoint))
    assert r.exit_code == 2 and "warm-starts from a policy file" in r.output
    r = cli(*train_args(few_episodes, out), "--engine", "rllib", "--envs", "3")
    assert r.exit_code == 2 and "--envs 3 does not split over --env-runners 2" in r.output
    assert not out.exists()


def test_an_address_nobody_answers_is_one_line(monkeypatch, tmp_path, few_episodes):
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:1")  # nothing listens on port 1
    r = cli(*train_args(few_episodes, tmp_path / "run"), "--engine", "rllib")
    assert r.exit_code == 2, r.output
    assert "cannot reach the Ray cluster at 127.0.0.1:1" in r.output
    assert "Traceback" not in r.output and len(r.output.strip().splitlines()) == 1


def test_every_runners_samples_are_waited_for_and_none_is_no_step():
    """RLlib's default drops the samples of a runner slower than 60 s (a short batch, seen on
    a loaded machine): the engine waits for all; an iteration that reports none (NaN) is 0."""
    from ray.rllib.utils.metrics import ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED

    assert rllib_engine.ppo_config(tiny(TEST_SPLIT, 64), 2).sample_timeout_s is None
    nan = {ENV_RUNNER_RESULTS: {NUM_ENV_STEPS_SAMPLED: float("nan")}}
    assert rllib_engine._sampled_steps(nan) == 0
    assert rllib_engine._sampled_steps({ENV_RUNNER_RESULTS: {NUM_ENV_STEPS_SAMPLED: 128}}) == 128


def test_an_iteration_without_samples_stops_the_run_with_a_checkpoint(
    ray_runtime, tmp_path, few_episodes, monkeypatch
):
    monkeypatch.setattr(rllib_engine, "_sampled_steps", lambda result: 0)
    out = tmp_path / "run"
    with pytest.raises(rllib_engine.EnvRunnerDied) as died:
        rllib_engine.train_rllib(tiny(few_episodes, 128), out, env_runners=0)
    assert str(died.value).startswith("an RLlib iteration sampled no env steps; saved ")
    assert died.value.path == out / "checkpoints" / "step_000000000.zip"
    assert died.value.path.is_file() and "--resume" in str(died.value)


@pytest.fixture(scope="module")
def killed_run(ray_runtime, tmp_path_factory, few_episodes):
    """A run of 2 env runners, one of them killed after the first iteration: (its folder,
    the EnvRunnerDied it raised)."""
    out = tmp_path_factory.mktemp("rllib") / "run"
    built = {}
    build, log = rllib_engine.build_algorithm, rllib_engine._log_result

    def keep(*args):
        built["algorithm"] = build(*args)
        return built["algorithm"]

    def kill_after_first_iteration(path, steps, result):
        log(path, steps, result)
        actors = built["algorithm"].env_runner_group._worker_manager.actors()
        ray_runtime.kill(next(iter(actors.values())), no_restart=True)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(rllib_engine, "build_algorithm", keep)
        patch.setattr(rllib_engine, "_log_result", kill_after_first_iteration)
        with pytest.raises(rllib_engine.EnvRunnerDied) as died:
            rllib_engine.train_rllib(tiny(few_episodes, 256), out, env_runners=2)
    return out, died.value


def test_a_dead_env_runner_stops_the_run_with_a_checkpoint(killed_run):
    out, died = killed_run
    assert str(died).startswith("an env runner failed (ActorDiedError: ")
    # 2 runners of 1 env x 64 steps (exact: each runner's vector env holds 1 env)
    assert died.path == out / "checkpoints" / "step_000000128.zip"
    assert "--resume" in str(died) and "\n" not in str(died)
    network = PolicyNetwork.load(out / "policy.pt")
    assert network.num_timesteps == 128 and network.depth_resolution == (36, 36)
    # the policy part RLlib trained, not its initialisation (log-stds start at 0)
    assert not torch.equal(network.log_std, torch.zeros(3))
    config = json.loads((out / "config.json").read_text())
    assert config["engine"] == "rllib" and config["env_runners"] == 2


def test_the_run_resumes_and_its_weights_evaluate_through_sos_policy(
    killed_run, tmp_path, few_episodes
):
    out, _ = killed_run
    with RunLock(out), pytest.raises(RunLockedError, match="being written by another run"):
        rllib_engine.train_rllib(tiny(few_episodes, 256), out, env_runners=0, resume=True)
    # a run resumed with another memory is refused as in the SB3 path (train.resumed_config)
    with pytest.raises(SosBenchError, match="resume it with --memory 0"):
        rllib_engine.train_rllib(
            tiny(few_episodes, 256, memory_cells=8), out, env_runners=0, resume=True
        )
    # resumed with the envs in this process (0 env runners: no process to start)
    policy = rllib_engine.train_rllib(tiny(few_episodes, 256), out, env_runners=0, resume=True)
    assert policy == out / "policy.pt"
    # RLlib samples 128 steps or one more here: its reset of an env after an episode takes
    # a step of the vector env of 2 without counting one
    steps = PolicyNetwork.load(policy).num_timesteps
    assert steps in (256, 257)
    names = sorted(p.name for p in (out / "checkpoints").iterdir())
    assert names == ["step_000000128.zip", f"step_{steps:09d}.zip"]
    rows = (out / "learning_curve.csv").read_text().splitlines()
    assert rows[0].startswith("timesteps,episodes") and rows[-1].startswith(f"{steps},")
    results = tmp_path / "results.json"
    r = CliRunner().invoke(
        main,
        [
            "evaluate",
            "--policy",
            "sos_bench.baselines.learned:SosPolicy",
            "--policy-arg",
            f"weights={policy}",
            "--episodes",
            str(few_episodes),
            "--mode",
            "ncns",
            "--max-steps",
            "20",
            "--workers",
            "1",
            "--quiet",
            "--out",
            str(results),
        ],
    )
    assert r.exit_code == 0, r.output
    assert len(json.loads(results.read_text())["episodes"]) == 4
