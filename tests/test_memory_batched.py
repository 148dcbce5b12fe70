"""MemoryBatch (sos_bench.memory): the egocentric memories of several slots updated in one call
give, bit for bit, what EgocentricMemory.update gives one observation at a time: the returned
views and the grids, across resets mid-way, slots that skip steps, tours and poses near or past
the grids' edge."""

import numpy as np
import pytest

from sos_bench.datasets import load_recipe
from sos_bench.memory import FIRST_MEMORY_CHANNELS, MEMORY_CHANNELS, EgocentricMemory, MemoryBatch
from sos_bench.spec import DEFAULT_SPEC

TEST_SPLIT = load_recipe("sos-procedural-v1").split("test").committed_path


def _random_obs(rng, step, landmark, tour):
    """An observation of the harness's form: depth with holes, far readings and every height
    band, a random previous action (turns, long and short steps), the landmark at
    ``landmark`` [2] (moved a little: a pose near the last one), past the grids' 24 m on some
    episodes."""
    depth = rng.uniform(0.0, DEFAULT_SPEC.max_depth, size=(64, 64)).astype(np.float32)
    depth[rng.random((64, 64)) < 0.05] = 0.0
    depth[rng.random((64, 64)) < 0.05] = DEFAULT_SPEC.max_depth
    prev = rng.uniform([0.0, 0.0, -1.0], [1.0, 1.0, 1.0], size=(4, 3))
    prev[0, 1] = rng.choice([prev[0, 1], 0.05])  # steps shorter than BUMP_MIN_STEP too
    vector = landmark + rng.normal(size=2) * 0.05
    obs = {
        "depth": depth,
        "target_vector": rng.normal(size=2) * 3.0 if tour else vector,
        "target_angle": np.array([0.0]),
        "prev_actions": prev,
        "step": np.array([step]),
    }
    if tour:
        obs["targets_vector"] = np.vstack([vector, rng.normal(size=(2, 2))])
    return obs


def _assert_same(single: EgocentricMemory, batch: MemoryBatch, slot: int) -> None:
    row = batch.rows[slot]
    assert np.array_equal(single.occupied, batch.occupied[row])
    assert np.array_equal(single.visits, batch.visits[row])
    assert np.array_equal(single.bumps, batch.bumps[row])
    assert np.array_equal(single.odometry.pose, batch.odometry[row].pose)


@pytest.mark.parametrize("channels", [MEMORY_CHANNELS, FIRST_MEMORY_CHANNELS])
def test_batched_update_is_the_per_observation_update(channels):
    rng = np.random.default_rng(30)
    slots = [4, 0, 9, 2, 7]
    singles = {s: EgocentricMemory(24, channels=channels) for s in slots}
    batch = MemoryBatch(24, channels=channels)
    steps = dict.fromkeys(slots, 0)
    landmark = {s: np.array([3.0, -1.0]) for s in slots}
    tour = dict.fromkeys(slots, False)
    compared = resets = 0
    for _ in range(60):
        # some slots skip a step (a finished episode's slot waits for the next one)
        active = [s for s in slots if rng.random() < 0.8] or slots[:1]
        for s in active:
            if steps[s] and rng.random() < 0.08:  # a new episode in this slot, mid-way
                steps[s] = 0
                landmark[s] = rng.choice([0.5, 3.0, 8.0, 12.0, 20.0, 60.0]) * rng.uniform(-1, 1, 2)
                tour[s] = bool(rng.random() < 0.5)
                singles[s].reset()
                batch.reset(s)
                resets += 1
        obs = [_random_obs(rng, steps[s], landmark[s], tour[s]) for s in active]
        views = batch.update(obs, active)
        assert views.dtype == np.float32 and views.shape == (len(active), channels, 24, 24)
        for k, (o, s) in enumerate(zip(obs, active, strict=True)):
            assert np.array_equal(singles[s].update(o), views[k])
            _assert_same(singles[s], batch, s)
            steps[s] += 1
            compared += 1
    assert compared > 200 and resets >= 5
    # the comparison saw every part of the memory
    rows = [batch.rows[s] for s in slots]
    assert batch.occupied[rows].any() and batch.visits[rows].max() > 1
    if channels == MEMORY_CHANNELS:
        assert batch.bumps[rows].any()


def test_batched_update_on_simulated_episodes():
    """Three slots over episodes of the committed test split (real depth, walls met, bumps),
    each slot starting its next episode when one ends."""
    from sos_bench.learn.envs import SosEnv

    env = SosEnv(TEST_SPLIT, mode="cs", max_steps=40)
    rng = np.random.default_rng(3)
    batch = MemoryBatch(24)
    singles = [EgocentricMemory(24) for _ in range(3)]
    sims: list = [None, None, None]
    obs: list = [None, None, None]
    queue = [0, 7, 13, 21, 26, 29]  # one scene
    compared = 0
    while queue or any(sim is not None for sim in sims):
        for slot in range(3):
            if sims[slot] is None and queue:
                env.prepare_reset(seed=0, options={"episode_index": queue.pop(0)})
                sims[slot] = env.current_sim
                obs[slot] = sims[slot].reset()
                singles[slot].reset()
                batch.reset(slot)
        live = [slot for slot in range(3) if sims[slot] is not None]
        views = batch.update([obs[s] for s in live], live)
        for k, slot in enumerate(live):
            assert np.array_equal(singles[slot].update(obs[slot]), views[k])
            _assert_same(singles[slot], batch, slot)
            compared += 1
            turn = rng.random() < 0.3
            action = np.array([1.0, 0.0, rng.uniform(-1, 1)]) if turn else np.array([0, 1.0, 0])
            obs[slot], done, _ = sims[slot].step(action)
            if done:
                sims[slot] = None
    assert compared > 100 and batch.bumps.any()


@pytest.mark.parametrize("corner", [(1, 1), (1, -1), (-1, 1), (-1, -1), (1, 0), (0, -1)])
def test_batched_view_at_the_grids_edges(corner):
    """A pose 5 cm inside the grids' edge (or corner) sees the cells of the last rows and
    columns as the per-observation view does (the batch's fixed window is moved inside)."""
    single, batch = EgocentricMemory(24), MemoryBatch(24)
    batch.reset(0)
    edge = single.size - 1
    rows = [0, 0, edge, edge, edge // 2, 0, edge]
    cols = [0, edge, 0, edge, edge, edge // 2, 3]
    single.occupied[rows, cols] = batch.occupied[0, rows, cols] = True
    pose = np.array(corner, dtype=float) * 23.95
    still = np.array([[0.0, 0.0, 0.0]])  # a step of 0 m: no turn, no bump
    for step, vector in enumerate([np.zeros(2), -pose]):
        obs = {"depth": np.zeros((64, 64), np.float32), "target_vector": vector}
        obs |= {"target_angle": np.zeros(1), "prev_actions": still, "step": np.array([step])}
        view = single.update(obs)
        assert np.array_equal(batch.update([obs], [0])[0], view)
    assert np.array_equal(single.odometry.pose, pose) and view[0].any()


def test_batched_update_needs_distinct_slots():
    batch = MemoryBatch(24)
    rng = np.random.default_rng(0)
    obs = [_random_obs(rng, 0, np.zeros(2), False) for _ in range(2)]
    with pytest.raises(ValueError, match="distinct"):
        batch.update(obs, [1, 1])
