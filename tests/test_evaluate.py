"""The harness end to end: plugins, oracles, determinism, resume, bad policies, results schema."""

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from sos_bench import evaluate as evaluate_mod
from sos_bench.cli import main
from sos_bench.conditions import Conditions
from sos_bench.errors import PolicyError, SosBenchError
from sos_bench.evaluate import EvaluationRequest, evaluate
from sos_bench.policies import load_policy, parse_policy_args
from sos_bench.results import read_trajectories

MODES = ("cs", "cns", "ncns")


# Property runs (same rows whatever the workers, resume, noise): the first 2 episodes of each
# scene, 30 steps each; what they check does not need whole episodes.
SHORT = {"max_episodes_per_scene": 2, "max_steps": 30}


@pytest.fixture(scope="module")
def episodes_file(episode_set):
    return episode_set(["procedural:3", "procedural:11"], 4, seed=5)


def request(episodes_file, policy, **kw):
    return EvaluationRequest(
        policy=policy,
        policy_args=kw.pop("args", {}),
        episodes=episodes_file,
        modes=kw.pop("modes", MODES),
        **kw,
    )


def test_inspection_oracle_is_perfect_in_every_mode(episodes_file, tmp_path):
    res = evaluate(
        request(episodes_file, "oracle-inspection", trajectories=True),
        tmp_path / "o.json",
        workers=1,
        progress=False,
    )
    assert res["privileged"] is True
    for mode in MODES:
        assert res["modes"][mode]["sr"]["mean"] == 1.0
        assert res["modes"][mode]["spl"]["mean"] == pytest.approx(1.0, abs=1e-9)
        assert res["modes"][mode]["collisions"]["mean"] == 0
    traj = read_trajectories(tmp_path / res["trajectories_file"])
    assert len(traj) == 8 * 3
    row = res["episodes"][0]
    poses = traj[(row["episode_id"], row["mode"])]
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T).sum()
    assert steps == pytest.approx(row["path_length"])


@pytest.mark.parametrize("visibility", ["depth", "depth5x5"])
def test_inspection_oracle_is_perfect_under_the_image_rules(episodes_file, tmp_path, visibility):
    """The ground truth is recomputed with the rule of the run, so the oracle that follows it
    still scores SR 100 % and SPL 1 (docs/spec.md section 6), and the rule is recorded."""
    conditions = Conditions(visibility=visibility)
    res = evaluate(
        request(episodes_file, "oracle-inspection", conditions=conditions),
        tmp_path / "o.json",
        workers=1,
        progress=False,
    )
    for mode in MODES:
        assert res["modes"][mode]["sr"]["mean"] == 1.0
        assert res["modes"][mode]["spl"]["mean"] == pytest.approx(1.0, abs=1e-9)
    assert res["conditions"] == {
        "visibility": visibility,
        "depth_noise": "none",
        "actuation_noise": "none",
    }
    assert list(res)[list(res).index("max_episodes_per_scene") + 1] == "conditions"


def test_default_conditions_leave_the_results_and_the_run_key_as_they_were(episodes_file, tmp_path):
    plain = request(episodes_file, "random", modes=("cs",), **SHORT)
    spelled = request(episodes_file, "random", modes=("cs",), conditions=Conditions(), **SHORT)
    assert plain.key("sha") == spelled.key("sha")
    assert request(
        episodes_file,
        "random",
        modes=("cs",),
        conditions=Conditions(depth_noise="stereo"),
        **SHORT,
    ).key("sha") != plain.key("sha")
    res = evaluate(spelled, tmp_path / "r.json", workers=1, progress=False)
    assert "conditions" not in res


def test_noisy_runs_are_reproducible_and_differ_from_noise_free_ones(episodes_file, tmp_path):
    noisy = Conditions(depth_noise="kinect", actuation_noise="locobot")
    a = evaluate(
        request(episodes_file, "obstacle-avoider", modes=("cns",), conditions=noisy, **SHORT),
        tmp_path / "a.json",
        workers=1,
        progress=False,
    )
    b = evaluate(
        request(episodes_file, "obstacle-avoider", modes=("cns",), conditions=noisy, **SHORT),
        tmp_path / "b.json",
        workers=2,
        progress=False,
    )
    clean = evaluate(
        request(episodes_file, "obstacle-avoider", modes=("cns",), **SHORT),
        tmp_path / "c.json",
        workers=1,
        progress=False,
    )
    assert len(a["episodes"]) == 4 and a["episodes"] == b["episodes"]
    assert a["episodes"] != clean["episodes"]


def test_evaluate_cli_takes_the_conditions(episodes_file, tmp_path):
    out = tmp_path / "cli.json"
    result = CliRunner().invoke(
        main,
        [
            "evaluate",
            "--policy",
            "random",
            "--episodes",
            str(episodes_file),
            "--mode",
            "cs",
            "--workers",
            "1",
            "--quiet",
            "--out",
            str(out),
            "--visibility",
            "depth",
            "--depth-noise",
            "stereo",
            "--actuation-noise",
            "locobot",
            "--max-steps",  # the conditions recorded are the property: SHORT's runs
            str(SHORT["max_steps"]),
            "--max-episodes-per-scene",
            str(SHORT["max_episodes_per_scene"]),
        ],
    )
    assert result.exit_code == 0, result.output
    assert json.loads(out.read_text())["conditions"] == {
        "visibility": "depth",
        "depth_noise": "stereo",
        "actuation_noise": "locobot",
    }
    bad = CliRunner().invoke(
        main,
        [
            "evaluate",
            "--policy",
            "random",
            "--episodes",
            str(episodes_file),
            "--out",
            str(out),
            "--visibility",
            "x",
        ],
    )
    assert bad.exit_code == 2 and "geometric" in bad.output


def test_navigation_oracle_succeeds_but_walks_at_least_as_far(episodes_file, tmp_path):
    nav = evaluate(
        request(episodes_file, "oracle-navigation", modes=("cns",)),
        tmp_path / "n.json",
        workers=1,
        progress=False,
    )
    from sos_bench.episodes import read_episodes

    assert nav["modes"]["cns"]["sr"]["mean"] == 1.0
    optimum = {e.episode_id: e.inspection_path_length for e in read_episodes(episodes_file)[0]}
    # it stops where T is first seen from its navigation path, which may be inside a cell of G
    # short of the cell's centre: up to half a cell diagonal before the optimum's end
    slack = 0.5 * np.hypot(0.05, 0.05)
    for row in nav["episodes"]:
        assert row["path_length"] >= optimum[row["episode_id"]] - slack
        assert row["spl"] <= 1.0 + 1e-12
    longer = [row["path_length"] > optimum[row["episode_id"]] + 0.05 for row in nav["episodes"]]
    assert sum(longer) >= len(longer) // 2  # and mostly farther: it is not the optimum


def test_results_schema(episodes_file, tmp_path):
    res = evaluate(
        request(episodes_file, "random", modes=("ncns",), seed=3),
        tmp_path / "r.json",
        workers=1,
        progress=False,
    )
    on_disk = json.loads((tmp_path / "r.json").read_text())
    assert on_disk == json.loads(json.dumps(res))
    for key in (
        "sos_bench_version",
        "git_hash",
        "episodes_sha256",
        "episodes_requested",
        "episodes_evaluated",
        "policy",
        "privileged",
        "seed",
        "modes",
        "episodes",
    ):
        assert key in on_disk
    import hashlib

    source = Path(__file__).resolve().parents[1] / "sos_bench" / "baselines" / "random_policy.py"
    assert on_disk["policy"] == {
        "id": "random",
        "args": {},
        "name": "Random",
        "sha256": hashlib.sha256(source.read_bytes()).hexdigest(),
    }
    agg = on_disk["modes"]["ncns"]
    for metric in ("sr", "spl", "soft_spl", "collisions"):
        assert agg[metric]["ci_low"] <= agg[metric]["mean"] <= agg[metric]["ci_high"]
    for row in on_disk["episodes"]:
        assert set(row) == {
            "episode_id",
            "scene_id",
            "mode",
            "success",
            "spl",
            "soft_spl",
            "path_length",
            "steps",
            "collisions",
            "outcome",
        }
        assert row["outcome"] in ("success", "timeout", "collision")
        assert (row["outcome"] == "success") == row["success"]
        assert 0 <= row["soft_spl"] <= 1 and 0 <= row["spl"] <= 1
        if row["outcome"] == "collision":
            assert row["collisions"] == 1


def test_same_results_whatever_the_worker_count(episodes_file, tmp_path):
    one = evaluate(
        request(episodes_file, "random", seed=9, **SHORT),
        tmp_path / "a.json",
        workers=1,
        progress=False,
    )
    two = evaluate(
        request(episodes_file, "random", seed=9, **SHORT),
        tmp_path / "b.json",
        workers=2,
        progress=False,
    )
    assert len(one["episodes"]) == 4 * 3
    assert one["episodes"] == two["episodes"] and one["modes"] == two["modes"]
    other = evaluate(
        request(episodes_file, "random", seed=10, **SHORT),
        tmp_path / "c.json",
        workers=1,
        progress=False,
    )
    assert other["episodes"] != one["episodes"]


def _interrupt_after(monkeypatch, n: int) -> dict:
    """run_episode raises KeyboardInterrupt after n calls (an interrupted evaluation); returns
    the call counter, so that a test can lift the limit (set "n" very negative)."""
    real = evaluate_mod.run_episode
    calls = {"n": 0}

    def dies(*args, **kw):
        calls["n"] += 1
        if calls["n"] > n:
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(evaluate_mod, "run_episode", dies)
    return calls


def test_resume_skips_finished_rows_and_gives_the_same_results(
    episodes_file, tmp_path, monkeypatch
):
    full = evaluate(
        request(episodes_file, "random", seed=4, **SHORT),
        tmp_path / "full.json",
        workers=1,
        progress=False,
    )
    real = evaluate_mod.run_episode
    calls = _interrupt_after(monkeypatch, 5)
    with pytest.raises(KeyboardInterrupt):
        evaluate(
            request(episodes_file, "random", seed=4, **SHORT),
            tmp_path / "part.json",
            workers=1,
            progress=False,
        )
    assert not (tmp_path / "part.json").exists()
    assert len(list((tmp_path / "part.json.parts").glob("*-*.json"))) == 5
    calls["n"] = -(10**9)
    counted = {"n": 0}

    def counting(*args, **kw):
        counted["n"] += 1
        return real(*args, **kw)

    monkeypatch.setattr(evaluate_mod, "run_episode", counting)
    resumed = evaluate(
        request(episodes_file, "random", seed=4, **SHORT),
        tmp_path / "part.json",
        workers=1,
        progress=False,
    )
    assert counted["n"] == 4 * 3 - 5
    assert resumed["episodes"] == full["episodes"]


def test_resume_refuses_rows_of_other_policy_code_or_weights(episodes_file, tmp_path, monkeypatch):
    plugin = tmp_path / "fixed.py"
    weights = tmp_path / "w.txt"
    plugin.write_text(
        textwrap.dedent(f"""
        import numpy as np
        class Forward:
            def __init__(self):
                self.weights_path = {str(weights)!r}
            def reset(self, *, seed):
                pass
            def act(self, obs):
                return np.array([0.0, 1.0, 0.0])
    """)
    )
    weights.write_text("one")
    loaded = load_policy(f"{plugin}:Forward")
    assert loaded.sha256 is not None and loaded.describe()["sha256"] == loaded.sha256
    real = evaluate_mod.run_episode
    _interrupt_after(monkeypatch, 2)
    req = request(episodes_file, f"{plugin}:Forward", modes=("cs",), max_steps=30)
    with pytest.raises(KeyboardInterrupt):
        evaluate(req, tmp_path / "r.json", workers=1, progress=False)
    monkeypatch.setattr(evaluate_mod, "run_episode", real)
    weights.write_text("two")  # retrained weights, same --policy string
    assert load_policy(f"{plugin}:Forward").sha256 != loaded.sha256
    with pytest.raises(SosBenchError, match="weights"):
        evaluate(req, tmp_path / "r.json", workers=1, progress=False)
    weights.write_text("one")
    res = evaluate(req, tmp_path / "r.json", workers=1, progress=False)
    assert res["policy"]["sha256"] == loaded.sha256 and len(res["episodes"]) == 8


BAD_POLICIES = textwrap.dedent("""
    import time
    import numpy as np

    class NoAct:
        def reset(self, *, seed): pass

    class NaNAction:
        def reset(self, *, seed): pass
        def act(self, obs): return np.array([0.0, np.nan, 0.0])

    class WrongShape:
        def reset(self, *, seed): pass
        def act(self, obs): return np.zeros(2)

    class Raises:
        def __init__(self): self.episodes = 0
        def reset(self, *, seed): self.episodes += 1
        def act(self, obs):
            if self.episodes >= 2:
                raise RuntimeError("boom")
            return np.array([1.0, 0.0, 1.0])

    class Hangs:
        def reset(self, *, seed): pass
        def act(self, obs):
            while True:
                time.sleep(0.01)

    class Configurable:
        name = "Configurable"
        def __init__(self, gain=1.0, label="x"):
            self.gain, self.label = gain, label
        def reset(self, *, seed): pass
        def act(self, obs): return np.array([1.0, 0.0, self.gain])
""")


@pytest.fixture()
def plugin_file(tmp_path):
    path = tmp_path / "my_policies.py"
    path.write_text(BAD_POLICIES)
    return path


@pytest.mark.parametrize(
    "cls, fragment",
    [
        ("NoAct", "has no act() method"),
        ("NaNAction", "step 0"),
        ("WrongShape", "step 0"),
        ("Raises", "RuntimeError: boom"),
    ],
)
def test_bad_policies_are_named_with_episode_and_step(
    episodes_file, plugin_file, tmp_path, cls, fragment
):
    out = tmp_path / f"{cls}.json"
    r = CliRunner().invoke(
        main,
        [
            "evaluate",
            "--policy",
            f"{plugin_file}:{cls}",
            "--episodes",
            str(episodes_file),
            "--mode",
            "cs",
            "--workers",
            "1",
            "--quiet",
            "--out",
            str(out),
        ],
    )
    assert r.exit_code == 2, r.output
    assert fragment in r.output and "Traceback" not in r.output
    if cls != "NoAct":
        assert "episode 'procedural-3:000" in r.output and cls in r.output
    assert not out.exists()


def test_an_exception_loses_no_finished_episode(episodes_file, plugin_file, tmp_path):
    with pytest.raises(PolicyError, match="procedural-3:0001"):
        evaluate(
            request(episodes_file, f"{plugin_file}:Raises", modes=("cs",)),
            tmp_path / "r.json",
            workers=1,
            progress=False,
        )
    assert len(list((tmp_path / "r.json.parts").glob("cs-*.json"))) == 1


def test_a_hanging_policy_is_stopped_by_the_step_timeout(episodes_file, plugin_file, tmp_path):
    with pytest.raises(PolicyError, match=r"did not return within 0\.2 s"):
        evaluate(
            request(episodes_file, f"{plugin_file}:Hangs", modes=("cs",), step_timeout=0.2),
            tmp_path / "h.json",
            workers=1,
            progress=False,
        )


def test_policy_loading_forms_and_errors(plugin_file, monkeypatch):
    monkeypatch.syspath_prepend(str(plugin_file.parent))
    by_module = load_policy("my_policies:Configurable", {"gain": 0.5})
    assert by_module.policy.gain == 0.5 and by_module.name == "Configurable"
    by_file = load_policy(
        f"{plugin_file}:Configurable", parse_policy_args(["gain=-1", "label=hello"])
    )
    assert by_file.policy.gain == -1 and by_file.policy.label == "hello"
    assert load_policy("random").privileged is False
    assert load_policy("oracle-inspection").privileged is True
    with pytest.raises(PolicyError, match="Did you mean 'Configurable'"):
        load_policy(f"{plugin_file}:Configurabel")
    with pytest.raises(PolicyError, match="cannot import module 'no_such_module'"):
        load_policy("no_such_module:X")
    with pytest.raises(PolicyError, match="Did you mean 'random'"):
        load_policy("randon")
    with pytest.raises(PolicyError, match="unexpected keyword"):
        load_policy(f"{plugin_file}:Configurable", {"gian": 2})
    with pytest.raises(PolicyError, match="not key=value"):
        parse_policy_args(["gain"])


def test_obstacle_avoider_moves_and_turns(episodes_file, tmp_path):
    res = evaluate(
        request(episodes_file, "obstacle-avoider", modes=("cs",), max_steps=30),
        tmp_path / "oa.json",
        workers=1,
        progress=False,
    )
    assert sum(r["path_length"] for r in res["episodes"]) > 0


class _RandomWithDepth:
    """``random``'s actions (its own class, read through its public API) from a policy that
    says it reads the depth image: each observation must hold one."""

    def __init__(self) -> None:
        from sos_bench.baselines.random_policy import RandomPolicy

        self._random = RandomPolicy()

    def reset(self, *, seed: int) -> None:
        self._random.reset(seed=seed)

    def act(self, obs):
        assert obs["depth"].shape == (128, 128)
        return self._random.act({k: v for k, v in obs.items() if k != "depth"})


def test_policies_that_read_no_depth_get_no_image_and_the_same_rows(
    episodes_file, tmp_path, monkeypatch
):
    """The oracles and random run without rendering (``reads_depth`` False: no depth in their
    observations) and their rows are those of a run that renders every frame, under depth and
    actuation noise too (a render draws only the depth noise's own stream)."""
    from sos_bench.baselines import random_policy

    assert [load_policy(p).reads_depth for p in ("random", "oracle-navigation")] == [False] * 2
    assert load_policy("oracle-tour").reads_depth is False
    assert load_policy("obstacle-avoider").reads_depth is True
    keys = set()
    act = random_policy.RandomPolicy.act

    def recording(self, obs):
        keys.update(obs)
        return act(self, obs)

    monkeypatch.setattr(random_policy.RandomPolicy, "act", recording)
    monkeypatch.setattr(evaluate_mod, "_RandomWithDepth", _RandomWithDepth, raising=False)
    noisy = Conditions(depth_noise="kinect", actuation_noise="locobot")
    for conditions in (Conditions(), noisy):
        rows = [
            evaluate(
                request(
                    episodes_file, policy, modes=("cs", "ncns"), conditions=conditions, **SHORT
                ),
                tmp_path / f"{policy.replace(':', '_')}-{conditions.is_default}.json",
                workers=1,
                progress=False,
            )["episodes"]
            for policy in ("random", "sos_bench.evaluate:_RandomWithDepth")
        ]
        assert len(rows[0]) == 8 and rows[0] == rows[1]
    assert "depth" not in keys and "target_vector" in keys


def test_reads_depth_must_be_a_bool(plugin_file, monkeypatch):
    monkeypatch.syspath_prepend(str(plugin_file.parent))
    loaded = load_policy("my_policies:Configurable")
    assert loaded.reads_depth is True  # the default: a plugin's observations hold depth
    monkeypatch.setattr(type(loaded.policy), "reads_depth", "no", raising=False)
    with pytest.raises(PolicyError, match="reads_depth must be True or False, got 'no'"):
        load_policy("my_policies:Configurable")
