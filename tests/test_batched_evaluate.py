"""evaluate with act_batch: one call per step for a scene's running episodes, the same rows."""

import textwrap

import pytest

from sos_bench.datasets import load_recipe
from sos_bench.errors import PolicyError
from sos_bench.evaluate import EvaluationRequest, evaluate
from sos_bench.policies import load_policy

TEST_SPLIT = load_recipe("sos-procedural-v1").split("test").committed_path


def _rows(policy, args, tmp_path, name, episodes=TEST_SPLIT, **kw):
    request = EvaluationRequest(
        policy=policy,
        policy_args=args,
        episodes=episodes,
        modes=kw.pop("modes", ("cs", "ncns")),
        max_episodes_per_scene=kw.pop("max_episodes_per_scene", 2),
        max_steps=kw.pop("max_steps", 40),
    )
    return evaluate(request, tmp_path / f"{name}.json", workers=1, progress=False)


@pytest.mark.parametrize("alias", ["sos", "ddppo"])  # deterministic, and sampled per slot
def test_batched_evaluation_gives_the_per_episode_rows(alias, tmp_path, committed_slice):
    """3 scenes of the committed test split, 2 episodes each, both modes: 4 jobs per scene on 3
    slots, so a slot freed by a finished episode takes the next one (reused mid-batch)."""
    episodes = committed_slice("sos-procedural-v1", scenes=3, per_scene=2)
    assert load_policy(alias).batch_size > 1
    batched = _rows(alias, {"batch_size": 3}, tmp_path, "batched", episodes)
    single = _rows(alias, {"batch_size": 1}, tmp_path, "single", episodes)
    assert batched["episodes"] == single["episodes"]
    assert batched["modes"] == single["modes"]
    assert len(batched["episodes"]) == 3 * 2 * 2
    # the comparison saw episodes that end at different steps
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
    results = _rows(
        "random", {}, tmp_path, "portable", modes=("cs",), max_episodes_per_scene=1, max_steps=5
    )
    assert results["episodes_file"] == "sos-procedural-v1/test.parquet"
