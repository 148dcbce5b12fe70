"""SoftSPL's goal distances: a field marched only as far as the start gives the full field's
values bit for bit, and a point beyond it falls back to the full field."""

import numpy as np

from sos_bench.context import SceneContext
from sos_bench.datasets import load_recipe
from sos_bench.episodes import read_episodes
from sos_bench.episodes.resolve import load_episode_scene
from sos_bench.evaluate import EpisodeJob, GoalFields, field_at
from sos_bench.geodesics import distance_field
from sos_bench.visibility import candidate_set

TEST_SPLIT = load_recipe("sos-procedural-v1").split("test").committed_path


def _scene_episodes(n_scenes=2, per_scene=6):
    episodes, meta = read_episodes(TEST_SPLIT)
    by_scene: dict[str, list] = {}
    for ep in episodes:
        by_scene.setdefault(ep.scene_id, []).append(ep)
    for scene_id in sorted(by_scene)[:n_scenes]:
        scene = load_episode_scene(meta, scene_id, episodes_path=TEST_SPLIT)
        yield SceneContext.from_scene(scene, meta.spec), by_scene[scene_id][:per_scene]


def test_a_limited_field_has_the_full_values_below_its_limit():
    for ctx, episodes in _scene_episodes(n_scenes=1, per_scene=4):
        for ep in episodes:
            G = candidate_set(ctx.grid, ctx.caster, ep.target_position, ctx.spec)
            full = distance_field(ctx.grid, G)
            limited = distance_field(ctx.grid, G, limit=2.0)
            finite = np.isfinite(limited)
            assert np.array_equal(limited[finite], full[finite])  # bit for bit
            assert (limited[finite] < 2.0).all()
            assert ((full >= 2.0) <= ~finite).all()  # nothing at or beyond the limit
            assert finite.sum() < np.isfinite(full).sum()  # it did stop early


def test_goal_fields_give_the_full_fields_distances():
    rng = np.random.default_rng(0)
    fell_back = 0
    for ctx, episodes in _scene_episodes():
        free_rows, free_cols = np.nonzero(ctx.grid.free)
        jobs = [
            EpisodeJob(i, ep, mode, 0) for i, ep in enumerate(episodes) for mode in ("cs", "ncns")
        ]
        fields = GoalFields(ctx, jobs)
        for job in jobs:
            G = candidate_set(ctx.grid, ctx.caster, job.episode.target_position, ctx.spec)
            full = distance_field(ctx.grid, G)
            k = rng.integers(len(free_rows))
            far = ctx.grid.cell_centers(free_rows[k : k + 1], free_cols[k : k + 1])[0]
            points = (
                [job.episode.start_position[:2], far]
                if job.mode == "ncns"
                else [job.episode.start_position[:2]]
            )
            expected = [field_at(ctx.grid, full, p) for p in points]
            assert fields.distances(job, points) == expected
            fell_back += int(job.mode == "ncns" and expected[1] >= GoalFields.band(job.episode))
    assert fell_back > 0  # some points lay beyond the first march


def test_a_limited_point_field_has_the_full_values_below_its_limit():
    """The ratio pre-check of episode sampling marches a point source's field only as far as it
    reads it: below the limit every value is the full field's bit for bit."""
    from sos_bench.grid import window_around

    for source in ("procedural:3", "procedural-v2:3003"):
        ctx = SceneContext.load(source)
        rows, cols = np.nonzero(ctx.grid.free)
        rng = np.random.default_rng(7)
        for k in rng.integers(len(rows), size=6):
            xy = ctx.grid.cell_centers(rows[k], cols[k])
            window, _ = window_around(ctx.grid, xy, 7.25)
            full = distance_field(window, xy)
            limit = float(rng.uniform(0.5, 6.5))
            limited = distance_field(window, xy, limit=limit)
            finite = np.isfinite(limited)
            assert np.array_equal(limited[finite], full[finite])  # bit for bit
            assert (limited[finite] < limit).all()
            assert ((full >= limit) <= ~finite).all()
            assert (np.isfinite(full) & (full < limit) <= finite).all()
