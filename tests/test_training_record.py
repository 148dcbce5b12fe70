"""How a learned policy was trained: its run config -> one line in results and leaderboards."""

from __future__ import annotations

import json

import pytest

from sos_bench.learn.runs import run_config_of, training_summary
from sos_bench.policies import LEARNED_ALIASES, load_policy


def test_the_summary_names_algorithm_task_steps_episodes_and_warm_start():
    config = {
        "task": "inspection",
        "mode": "ncns",
        "steps": 3_000_000,
        "seed": 0,
        "episodes": "train.parquet",
        "episodes_sha256": "ab" * 32,
        "init": {"file": "sos.pt", "sha256": "cd" * 32},
        "ceilings": {"variants": 6},
    }
    assert training_summary(config, 1_750_008) == (
        "PPO; inspection reward; mode ncns; 1,750,008 steps; episodes train.parquet; seed 0; "
        "warm start from sos.pt; randomised ceilings"
    )
    chained = dict(config, learning_rate=1e-4, init={"file": "step_1.zip", "from": "run A"})
    assert training_summary(chained, 5).endswith(
        "warm start from step_1.zip (run A); learning rate 0.0001; randomised ceilings"
    )
    assert "learning rate" not in training_summary(dict(config, learning_rate=3e-4), 5)
    assert training_summary(dict(config, memory_cells=24), 5).endswith(
        "randomised ceilings; egocentric memory 24 x 24"
    )
    assert "memory" not in training_summary(config, 5)
    assert training_summary(dict(config, max_action_std=0.15), 5).endswith(
        "randomised ceilings; action std capped at 0.15"
    )
    assert "capped" not in training_summary(config, 5)
    assert training_summary(dict(config, collision_penalty=0.2), 5).endswith(
        "randomised ceilings; collision penalty 0.2 per step"
    )
    assert "penalty" not in training_summary(config, 5)
    live = {
        "algorithm": "dagger",
        "task": "pointnav",
        "dataset": "sos-procedural-v2",
        "split": "train",
        "steps": 10,
    }
    assert training_summary(live, None) == (
        "DAGGER; imitation of the navigation oracle; 10 steps; episodes sos-procedural-v2 train "
        "(sampled on the fly)"
    )


def test_the_run_config_is_found_beside_the_weights(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"task": "pointnav"}))
    assert run_config_of(run / "policy.pt") == {"task": "pointnav"}
    (tmp_path / "mine-config.json").write_text(json.dumps({"task": "inspection"}))
    assert run_config_of(tmp_path / "mine.pt") == {"task": "inspection"}
    (tmp_path / "bad-config.json").write_text("{")
    assert run_config_of(tmp_path / "bad.pt") is None
    assert run_config_of(tmp_path / "none" / "x.pt") is None


@pytest.mark.parametrize("alias", LEARNED_ALIASES)
def test_results_of_the_shipped_learned_policies_say_how_they_were_trained(alias):
    described = load_policy(alias).describe()
    assert "steps" in described["training"] and "episodes" in described["training"]
    assert "training" not in load_policy("random").describe()


def test_a_policy_whose_training_is_not_one_line_is_refused(tmp_path):
    from sos_bench.errors import PolicyError

    plugin = tmp_path / "p.py"
    plugin.write_text(
        "class P:\n    training = 'a\\nb'\n    def reset(self, *, seed): pass\n"
        "    def act(self, obs): return [1.0, 0.0, 0.0]\n"
    )
    with pytest.raises(PolicyError, match="one line"):
        load_policy(f"{plugin}:P")
