"""`sos-bench train --vec-env processes`: PPO over SosProcessVecEnv's worker processes
(sos_bench.learn.vecenv; its bits against DummyVecEnv are tests/test_vecenv.py's), and a worker
that dies mid-training: the run stops with the worker's error in one line and a checkpoint it
resumes from, never a hang."""

import json
import os
import signal

import pytest
from click.testing import CliRunner

from sos_bench.cli import main
from sos_bench.datasets import load_recipe

TEST_SPLIT = load_recipe("sos-procedural-v1").split("test").committed_path
TINY = ["--task", "inspection", "--envs", "2", "--depth-size", "36", "--episodes", str(TEST_SPLIT)]


def _train(out, steps, *extra):
    return CliRunner().invoke(
        main,
        [
            "train",
            *TINY,
            "--steps",
            str(steps),
            "--out",
            str(out),
            "--vec-env",
            "processes",
            *extra,
        ],
    )


def test_a_worker_that_dies_stops_the_run_with_a_checkpoint_it_resumes_from(tmp_path, monkeypatch):
    import sos_bench.learn.fast_ppo as fast_ppo

    original = fast_ppo.FastPPO.train

    def train_then_kill_a_worker(model):
        original(model)
        if model.num_timesteps <= 512:  # after the first update: worker 1 is killed
            process = model.env.processes[1]
            os.kill(process.pid, signal.SIGKILL)
            process.join(10)

    monkeypatch.setattr(fast_ppo.FastPPO, "train", train_then_kill_a_worker)
    out = tmp_path / "run"
    r = _train(out, 1024, "--workers", "2")
    assert r.exit_code == 2, r.output  # a SosBenchError: one line
    line = r.output.strip().splitlines()[-1]
    assert "worker 1 of 2" in line and "killed by SIGKILL" in line and "--resume" in line, line
    assert "Traceback" not in r.output
    ckpts = sorted((out / "checkpoints").glob("step_*.zip"))
    assert ckpts and int(ckpts[-1].stem.split("_")[1]) >= 512  # the first rollout's update

    monkeypatch.setattr(fast_ppo.FastPPO, "train", original)
    r = _train(out, 1024, "--workers", "2", "--resume")
    assert r.exit_code == 0, r.output
    assert (out / "policy.pt").is_file()
    assert json.loads((out / "config.json").read_text())["steps"] == 1024
    ckpts = sorted((out / "checkpoints").glob("step_*.zip"))
    assert int(ckpts[-1].stem.split("_")[1]) >= 1024


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--workers", "3"], "--workers 3 is more than --envs 2"),
        (["--vec-env", "batched", "--workers", "2"], "--workers is for --vec-env processes"),
    ],
)
def test_bad_worker_counts_are_usage_errors(tmp_path, args, message):
    r = CliRunner().invoke(
        main,
        [
            "train",
            *TINY,
            "--steps",
            "8",
            "--out",
            str(tmp_path / "r"),
            "--vec-env",
            "processes",
            *args,
        ],
    )
    assert r.exit_code == 2 and message in r.output, r.output
    assert not (tmp_path / "r").exists()


def test_help_documents_the_workers_and_the_update_threads():
    r = CliRunner().invoke(main, ["train", "--help"])
    assert r.exit_code == 0
    for option in ("--vec-env", "processes", "--workers", "--update-threads", "OMP_NUM_THREADS"):
        assert option in r.output, option
