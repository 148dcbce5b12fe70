"""evaluate with act_batch: one call per step for a scene's running episodes, the same rows."""

import textwrap

import pytest

from sos_bench.datasets import load_recipe
from sos_bench.errors import PolicyError
from sos_bench.evaluate import EvaluationRequest, evaluate
from sos_bench.policies import load_policy

TEST_SPLIT = load_recipe("sos-procedural-v1").split("test").committed_path


def _rows(policy, args, tmp_path, name):
    request = EvaluationRequest(
        policy=policy,
        policy_args=args,
        episodes=TEST_SPLIT,
        modes=("cs", "ncns"),
        max_episodes_per_scene=2,
        max_steps=40,
    )
    return evaluate(request, tmp_path / f"{name}.json", workers=1, progress=False)


@pytest.mark.parametrize("alias", ["sos", "ddppo"])  # deterministic, and sampled per slot
def test_batched_evaluation_gives_the_per_episode_rows(alias, tmp_path):
    assert load_policy(alias).batch_size > 1
    batched = _rows(alias, {"batch_size": 7}, tmp_path, "batched")
    single = _rows(alias, {"batch_size": 1}, tmp_path, "single")
    assert batched["episodes"] == single["episodes"]
    assert batched["modes"] == single["modes"]
    assert len(batched["episodes"]) == 14 * 2 * 2
    # the comparison saw episodes that end at different steps (slots reused mid-batch)
    assert len({row["steps"] for row in batched["episodes"]}) > 3


def _plugin(tmp_path, body):
    path = tmp_path / "plugin.py"
    path.write_text(textwrap.dedent(body))
    return f"{path}:P"


def test_a_batched_policy_needs_a_slot_in_reset(tmp_path):
    spec = _plugin(
        tmp_path,
        """
        class P:
            def reset(self, *, seed): pass
            def act(self, obs): return [0, 0, 0]
            def act_batch(self, obs_list, slots): return [[0, 0, 0]] * len(obs_list)
    """,
    )
    with pytest.raises(PolicyError, match="reset\\(\\) takes no slot"):
        load_policy(spec)


def test_act_batch_returning_too_few_actions_is_named(tmp_path):
    spec = _plugin(
        tmp_path,
        """
        class P:
            batch_size = 4
            def reset(self, *, seed, slot=0): pass
            def act(self, obs): return [0, 0, 0]
            def act_batch(self, obs_list, slots): return [[1, 0, 1]]
    """,
    )
    with pytest.raises(PolicyError, match="act_batch\\(\\) returned 1 actions for 4"):
        _rows(spec, {}, tmp_path, "short")


def test_results_name_a_committed_split_portably(tmp_path):
    results = _rows("random", {}, tmp_path, "portable")
    assert results["episodes_file"] == "sos-procedural-v1/test.parquet"
