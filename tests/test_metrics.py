"""Per-episode metrics (hand-computed), the stratified bootstrap and the aggregates."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sos_bench.metrics import aggregate, bootstrap_ci, per_scene, soft_spl, spl

# ------------------------------------------------------------------------------------ SPL


def test_spl_hand_values():
    out = spl([True, True, True, False], [2.0, 3.0, 4.0, 2.0], [4.0, 3.0, 5.0, 2.0])
    np.testing.assert_allclose(out, [0.5, 1.0, 0.8, 0.0])
    assert out.dtype == np.float64 and out.shape == (4,)


def test_spl_shorter_path_than_shortest_cannot_exceed_one():
    # p < l (e.g. a continuous path cutting a grid corner): max(p, l) caps SPL at 1
    np.testing.assert_allclose(spl([True], [3.0], [2.5]), [1.0])


def test_spl_failure_is_zero_whatever_the_path():
    np.testing.assert_array_equal(spl([False, False], [1.0, 1.0], [1.0, 0.5]), [0.0, 0.0])


def test_spl_zero_shortest_gives_success():
    # l == 0: target visible from the start; SPL = s whatever p is
    np.testing.assert_array_equal(
        spl([True, True, False], [0.0, 0.0, 0.0], [0.0, 2.0, 0.0]), [1.0, 1.0, 0.0]
    )


def test_spl_accepts_zero_one_success():
    np.testing.assert_allclose(spl([1, 0], [1.0, 1.0], [2.0, 2.0]), [0.5, 0.0])


@pytest.mark.parametrize(
    "arg, bad",
    [
        ("success", [1, float("nan")]),
        ("shortest", [1.0, float("nan")]),
        ("shortest", [1.0, float("inf")]),
        ("path_length", [1.0, -float("inf")]),
        ("path_length", [1.0, -1.0]),
        ("success", [1, 2]),
    ],
)
def test_spl_rejects_bad_input_naming_the_argument(arg, bad):
    kwargs = {"success": [1, 1], "shortest": [1.0, 1.0], "path_length": [1.0, 1.0], arg: bad}
    with pytest.raises(ValueError, match=arg):
        spl(**kwargs)


def test_spl_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match="shape"):
        spl([True, True], [1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="1-D"):
        spl([[True]], [[1.0]], [[1.0]])


# -------------------------------------------------------------------------------- SoftSPL


def test_soft_spl_hand_values():
    # progress 1, efficiency 2/4 -> 0.5; progress 0.5, efficiency 1 -> 0.5;
    # ended farther than the start -> 0; progress 0.75, eff 4/5 -> 0.6
    out = soft_spl([0.0, 1.0, 3.0, 1.0], [2.0, 2.0, 2.0, 4.0], [4.0, 1.0, 3.0, 5.0])
    np.testing.assert_allclose(out, [0.5, 0.5, 0.0, 0.6])


def test_soft_spl_short_path_capped_and_zero_start():
    np.testing.assert_allclose(soft_spl([0.0], [3.0], [1.0]), [1.0])
    np.testing.assert_array_equal(soft_spl([0.0, 0.0], [0.0, 0.0], [0.0, 5.0]), [1.0, 1.0])


@pytest.mark.parametrize("arg", ["d_final", "d_start", "path_length"])
def test_soft_spl_rejects_non_finite(arg):
    kwargs = {"d_final": [1.0], "d_start": [1.0], "path_length": [1.0], arg: [float("nan")]}
    with pytest.raises(ValueError, match=arg):
        soft_spl(**kwargs)


# ------------------------------------------------------------------------------ bootstrap


def test_bootstrap_deterministic_and_seed_dependent():
    rng = np.random.default_rng(3)
    v = rng.random(60)
    strata = [f"scene{i % 5}" for i in range(60)]
    a = bootstrap_ci(v, strata, seed=7)
    assert a == bootstrap_ci(v, strata, seed=7)
    assert a != bootstrap_ci(v, strata, seed=8)
    assert all(isinstance(x, float) for x in a)


def _reference_ci(v: np.ndarray, strata: list, seed: int) -> tuple[float, float, float]:
    """The documented bootstrap of the mean, drawn afresh (one chunk: 2,000 x N < 4M)."""
    groups: dict = {}
    for i, key in enumerate(strata):
        groups.setdefault(key, []).append(i)
    rng = np.random.default_rng(seed)
    idx = np.concatenate(
        [np.array(m)[rng.integers(0, len(m), size=(2000, len(m)))] for m in groups.values()],
        axis=1,
    )
    alpha = (1 - 0.95) / 2  # as bootstrap_ci computes it: 2.5000000000000022 %
    low, high = np.percentile(v[idx].mean(axis=1), [100 * alpha, 100 * (1 - alpha)])
    mean = float(v.mean())
    return (mean, min(float(low), mean), max(float(high), mean))


def test_bootstrap_draws_shared_between_metrics_are_each_calls_own_draw():
    """The resample indices are drawn once per (seed, strata, R) and reused (every metric and
    mode of a results file): each interval is still the one its own draw gives, for other
    values on the same strata, other strata of the same sizes and another seed."""
    rng = np.random.default_rng(5)
    strata = [f"scene{i % 4}" for i in range(60)]
    moved = [strata[i] for i in rng.permutation(60)]  # the same stratum sizes, other members
    for values in (rng.random(60), rng.random(60), rng.exponential(size=60)):
        for labels, seed in ((strata, 3), (moved, 3), (strata, 4), (strata, 3)):
            assert bootstrap_ci(values, labels, seed=seed) == _reference_ci(values, labels, seed)


def test_bootstrap_brackets_the_mean():
    rng = np.random.default_rng(0)
    for trial in range(20):
        v = rng.exponential(size=int(rng.integers(2, 50)))
        strata = rng.integers(0, 3, size=v.size).tolist()
        mean, low, high = bootstrap_ci(v, strata, seed=trial, n_resamples=500)
        assert mean == pytest.approx(v.mean())
        assert low <= mean <= high
        assert low < high


def test_bootstrap_coverage_on_bernoulli():
    # 200 experiments of 120 Bernoulli(p) episodes over 4 scenes: the 95 % CI should hold p
    # in about 95 % of them
    p, hits, trials = 0.3, 0, 200
    data_rng = np.random.default_rng(12345)
    strata = [f"s{i % 4}" for i in range(120)]
    for t in range(trials):
        v = data_rng.random(120) < p
        _mean, low, high = bootstrap_ci(v, strata, seed=t, n_resamples=1000)
        hits += low <= p <= high
    assert 0.88 <= hits / trials <= 0.99


def test_bootstrap_stratification_keeps_stratum_sizes():
    # one scene all successes, one none: every resample has 7 successes out of 20, so the
    # interval is a single point equal to the pooled mean
    v = np.r_[np.ones(7), np.zeros(13)].astype(bool)
    strata = ["good"] * 7 + ["bad"] * 13
    mean, low, high = bootstrap_ci(v, strata, seed=0)
    assert mean == low == high == pytest.approx(7 / 20)
    # interleaved order changes nothing
    order = np.random.default_rng(1).permutation(20)
    assert bootstrap_ci(v[order], [strata[i] for i in order], seed=0) == (mean, low, high)
    # without strata the same data does vary
    _m, lo2, hi2 = bootstrap_ci(v, None, seed=0)
    assert lo2 < mean < hi2


def test_bootstrap_degenerate_cases():
    assert all(math.isnan(x) for x in bootstrap_ci([], [], seed=0))
    assert bootstrap_ci([0.1] * 10, ["a"] * 10, seed=0) == (0.1, 0.1, 0.1)
    assert bootstrap_ci([2.5], ["a"], seed=0) == (2.5, 2.5, 2.5)


def test_bootstrap_other_statistic_and_confidence():
    v = np.arange(50, dtype=float)
    m, lo, hi = bootstrap_ci(v, None, seed=0, statistic=np.median)
    assert m == 24.5 and lo <= m <= hi
    # a statistic without `axis` falls back to a per-resample loop, same numbers
    m2, lo2, hi2 = bootstrap_ci(
        v, None, seed=0, statistic=lambda x: float(np.median(x)), n_resamples=300
    )
    assert (m2, lo2, hi2) == bootstrap_ci(v, None, seed=0, statistic=np.median, n_resamples=300)
    _m, lo50, hi50 = bootstrap_ci(v, None, seed=0, confidence=0.5)
    _m, lo99, hi99 = bootstrap_ci(v, None, seed=0, confidence=0.99)
    assert lo99 < lo50 < hi50 < hi99


def test_bootstrap_errors():
    with pytest.raises(ValueError, match="strata"):
        bootstrap_ci([1.0, 2.0], ["a"], seed=0)
    with pytest.raises(ValueError, match="values"):
        bootstrap_ci([1.0, float("nan")], ["a", "a"], seed=0)
    with pytest.raises(ValueError, match="values"):
        bootstrap_ci([[1.0, 2.0]], None, seed=0)
    with pytest.raises(ValueError, match="n_resamples"):
        bootstrap_ci([1.0, 2.0], None, seed=0, n_resamples=0)
    with pytest.raises(ValueError, match="confidence"):
        bootstrap_ci([1.0, 2.0], None, seed=0, confidence=1.0)


# ----------------------------------------------------------------------------- aggregates


def _rows(n=40):
    return [
        {
            "episode_id": str(i),
            "scene_id": f"scene{i % 4}",
            "success": i % 3 == 0,
            "spl": 0.6 if i % 3 == 0 else 0.0,
            "soft_spl": 0.25 + 0.01 * (i % 7),
            "collisions": i % 5,
            "mode": "cs",
        }
        for i in range(n)
    ]


def test_aggregate_shape_values_and_json():
    rows = _rows()
    out = aggregate(rows, seed=0)
    assert set(out) == {"sr", "spl", "soft_spl", "collisions", "episodes"}
    assert out["episodes"] == 40
    assert out["sr"]["mean"] == pytest.approx(14 / 40)
    assert out["spl"]["mean"] == pytest.approx(0.6 * 14 / 40)
    assert out["collisions"]["mean"] == pytest.approx(np.mean([i % 5 for i in range(40)]))
    for key in ("sr", "spl", "soft_spl", "collisions"):
        b = out[key]
        assert set(b) == {"mean", "ci_low", "ci_high"}
        assert b["ci_low"] <= b["mean"] <= b["ci_high"]
        assert all(type(x) is float for x in b.values())
    assert out["sr"]["ci_low"] >= 0.0 and out["sr"]["ci_high"] <= 1.0
    assert json.loads(json.dumps(out, allow_nan=False)) == out
    assert aggregate(rows, seed=0) == out


def test_aggregate_empty_is_null_not_nan():
    out = aggregate([], seed=0)
    assert out["episodes"] == 0
    assert out["sr"] == {"mean": None, "ci_low": None, "ci_high": None}
    json.dumps(out, allow_nan=False)


def test_aggregate_errors_name_row_and_field():
    rows = _rows(3)
    del rows[1]["spl"]
    with pytest.raises(ValueError, match=r"row 1 \(episode '1'\).*spl"):
        aggregate(rows, seed=0)
    rows = _rows(3)
    rows[2]["soft_spl"] = float("nan")
    with pytest.raises(ValueError, match="soft_spl"):
        aggregate(rows, seed=0)


def test_per_scene():
    rows = _rows()
    out = per_scene(rows, seed=0)
    assert list(out) == ["scene0", "scene1", "scene2", "scene3"]
    for sid, block in out.items():
        mine = [r for r in rows if r["scene_id"] == sid]
        assert block == aggregate(mine, seed=0)
        assert block["episodes"] == 10
    assert per_scene([], seed=0) == {}
