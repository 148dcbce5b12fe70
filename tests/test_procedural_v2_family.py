"""procedural_v2_family (a seed's family without its plan) and the cached procedural_v2_plan."""

import numpy as np
import pytest

from sos_bench.scenes.procedural_v2 import (
    FAMILIES,
    build_procedural_v2_plan,
    plan_mesh,
    procedural_v2_family,
    procedural_v2_plan,
)

# seeds 0..9 show all four families (0 slam, 1 hall, 3 office, 9 apartment); each plan costs
# about 0.7 s of CPU, so test_procedural_v2.py's 40 plans are not built a second time here
SEEDS = range(10)
ONE_OF_EACH = (0, 1, 3, 9)


def test_the_family_is_the_plans_family():
    families = [procedural_v2_family(s) for s in SEEDS]
    assert families == [procedural_v2_plan(s).family for s in SEEDS]
    assert set(families) == set(FAMILIES)  # every family is compared, not one of them
    assert [families[s] for s in ONE_OF_EACH] == ["slam", "hall", "office", "apartment"]


def test_the_family_of_a_numpy_integer_seed():
    assert procedural_v2_family(np.int64(3)) == procedural_v2_family(3) == "office"


def test_the_plan_is_cached():
    a = procedural_v2_plan(5)
    assert procedural_v2_plan(5) is a
    assert procedural_v2_plan(np.int64(5)) is a
    assert procedural_v2_plan(6) is not a


@pytest.mark.parametrize("seed", ONE_OF_EACH)
def test_a_cached_plan_gives_the_bytes_of_a_fresh_one(seed):
    cached = procedural_v2_plan(seed)
    fresh = build_procedural_v2_plan(seed)  # built again, around the cache
    assert fresh is not cached
    fields = ("seed", "family", "size", "wall_height", "turn", "spaces", "openings", "solids")
    assert [repr(getattr(fresh, f)) for f in fields] == [repr(getattr(cached, f)) for f in fields]
    assert fresh.traits == cached.traits
    assert (fresh.state is None) == (cached.state is None) == (seed != 0)
    for x, y in zip(plan_mesh(fresh), plan_mesh(cached), strict=True):
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()


def test_a_cached_slam_map_cannot_be_changed():
    state = procedural_v2_plan(0).state
    assert state is not None
    before = state.tobytes()
    with pytest.raises(ValueError, match="read-only"):
        state[0, 0] = 1
    assert procedural_v2_plan(0).state.tobytes() == before
