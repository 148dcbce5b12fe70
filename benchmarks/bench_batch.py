"""Batched stepping: env steps/s of ``step_many`` against one ``EpisodeSim.step`` at a time on
the same episodes and actions (random actions, 64 x 64 depth, mode cs); the egocentric memory's
update (``MemoryBatch`` over 32 episodes against ``EgocentricMemory.update`` per observation,
the same arrays checked); and the batched evaluation of the shipped ``sos`` (with its memory)
against the same policy called per episode (``--policy-arg batch_size=1``): EVAL_SCENES scenes
x EVAL_EPISODES_PER_SCENE episodes of the committed test split, every mode, ``--workers 1``,
REPEATS runs of each interleaved (medians), wall and CPU time, the rows compared. Each ratio
is measured in one run. About 2 minutes on the idle 2-core machine.

Run: `make bench` or `.venv/bin/python -m benchmarks.bench_batch`.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from sos_bench.batchsim import reset_many, step_many
from sos_bench.context import SceneContext
from sos_bench.datasets import load_recipe
from sos_bench.episodes import read_episodes
from sos_bench.episodes.io import write_episodes
from sos_bench.episodes.resolve import load_episode_scene
from sos_bench.episodes.schema import Episode, EpisodeSetMetadata
from sos_bench.evaluate import EvaluationRequest, evaluate
from sos_bench.memory import EgocentricMemory, MemoryBatch
from sos_bench.sim import EpisodeSim

from .common import print_table

STEPS = 30
EVAL_SCENES = 3
EVAL_EPISODES_PER_SCENE = 20
REPEATS = 3
MEMORY_EPISODES = 32


def _random_actions(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform([0.0, 0.0, -1.0], [1.0, 1.0, 1.0], size=(STEPS, n, 3))


def _env_rates(context: SceneContext, episodes: list[Episode], n: int) -> tuple[float, float]:
    eps = [episodes[k % len(episodes)] for k in range(n)]
    actions = _random_actions(n, n)

    def sims() -> list[EpisodeSim]:
        return [
            EpisodeSim(context, ep, "cs", depth_resolution=(64, 64), max_steps=10**6) for ep in eps
        ]

    single = sims()
    t0 = time.perf_counter()
    for sim in single:
        sim.reset()
    for step in range(STEPS):
        for sim, action in zip(single, actions[step], strict=True):
            sim.step(action)
    t_single = time.perf_counter() - t0
    batch = sims()
    t0 = time.perf_counter()
    reset_many(batch)
    for step in range(STEPS):
        step_many(batch, actions[step])
    t_batch = time.perf_counter() - t0
    for a, b in zip(single, batch, strict=True):
        assert a.trajectory.tobytes() == b.trajectory.tobytes()
    steps = n * (STEPS + 1)
    return steps / t_single, steps / t_batch


def _memory_rates(context: SceneContext, episodes: list[Episode]) -> tuple[float, float, float]:
    """(ms per observation of EgocentricMemory.update one observation at a time, of
    MemoryBatch over MEMORY_EPISODES episodes, of MemoryBatch a batch of one): CPU time, the
    observations of MEMORY_EPISODES episodes under random actions (cs), the arrays checked."""
    eps = [episodes[k % len(episodes)] for k in range(MEMORY_EPISODES)]
    actions = _random_actions(MEMORY_EPISODES, 1)
    sims = [EpisodeSim(context, ep, "cs", depth_resolution=(64, 64), max_steps=10**6) for ep in eps]
    steps = [[sim.reset() for sim in sims]]
    for step in range(STEPS):
        steps.append([sim.step(a)[0] for sim, a in zip(sims, actions[step], strict=True)])
    slots = list(range(MEMORY_EPISODES))
    n = len(steps) * MEMORY_EPISODES
    times: dict[str, list[float]] = {}
    for _ in range(REPEATS):
        singles = [EgocentricMemory() for _ in slots]
        c0 = time.process_time()
        single = [[m.update(o) for m, o in zip(singles, obs, strict=True)] for obs in steps]
        c1 = time.process_time()
        batch = MemoryBatch(slots=MEMORY_EPISODES)
        batched = [batch.update(obs, slots) for obs in steps]
        c2 = time.process_time()
        one = MemoryBatch()
        for s in slots:
            one.reset(s)
            for obs in steps:
                one.update([obs[s]], [s])
        c3 = time.process_time()
        for name, dt in (("single", c1 - c0), ("batch", c2 - c1), ("one", c3 - c2)):
            times.setdefault(name, []).append(1e3 * dt / n)
        for views, arrays in zip(batched, single, strict=True):
            assert all(np.array_equal(v, a) for v, a in zip(views, arrays, strict=True))
    single_ms, batch_ms, one_ms = (statistics.median(times[k]) for k in ("single", "batch", "one"))
    return single_ms, batch_ms, one_ms


def _slice(path: Path) -> Path:
    """The first EVAL_EPISODES_PER_SCENE episodes of the first EVAL_SCENES scenes of the
    committed sos-procedural-v1 test split, as their own episode file at ``path``."""
    episodes, meta = read_episodes(load_recipe("sos-procedural-v1").split("test").committed_path)
    ids = list(dict.fromkeys(e.scene_id for e in episodes))[:EVAL_SCENES]
    keep = [
        e for s in ids for e in [x for x in episodes if x.scene_id == s][:EVAL_EPISODES_PER_SCENE]
    ]
    scenes = {s: meta.scenes[s] for s in ids}
    write_episodes(
        path, keep, EpisodeSetMetadata(spec=meta.spec, generator=meta.generator, scenes=scenes)
    )
    return path


def _eval_run(
    episodes: Path, batch_size: int, out: Path, per_scene: int | None = None
) -> tuple[float, float, list]:
    """(wall s, CPU s of this process, the rows) of evaluate --policy sos on ``episodes``,
    every mode, --workers 1 (everything in this process, so CPU time counts it all; the
    machine may be shared)."""
    request = EvaluationRequest(
        policy="sos",
        policy_args={"batch_size": batch_size},
        episodes=episodes,
        modes=("cs", "cns", "ncns"),
        max_episodes_per_scene=per_scene,
    )
    t0, c0 = time.perf_counter(), time.process_time()
    results = evaluate(request, out, workers=1, progress=False)
    return time.perf_counter() - t0, time.process_time() - c0, results["episodes"]


def main() -> None:
    split = load_recipe("sos-procedural-v1").split("test")
    episodes, meta = read_episodes(split.committed_path)
    scene_id = episodes[0].scene_id
    eps = [e for e in episodes if e.scene_id == scene_id]
    context = SceneContext.from_scene(load_episode_scene(meta, scene_id), meta.spec)
    rows = []
    for n in (8, 32):
        single, batched = _env_rates(context, eps, n)
        rows.append([n, f"{single:,.0f}", f"{batched:,.0f}", f"{batched / single:.2f}"])
    print_table(
        f"Batched vs per-episode env steps on {scene_id} (random actions, cs, 64x64, one process)",
        ["episodes", "per-episode steps/s", "step_many steps/s", "ratio"],
        rows,
    )

    single_ms, batch_ms, one_ms = _memory_rates(context, eps)
    print_table(
        f"The egocentric memory's update on {scene_id} ({MEMORY_EPISODES} episodes x "
        f"{STEPS + 1} observations, random actions, cs; CPU ms per observation, median of "
        f"{REPEATS}; the same arrays)",
        ["EgocentricMemory.update", f"MemoryBatch ({MEMORY_EPISODES})", "MemoryBatch (1)", "ratio"],
        [[f"{single_ms:.3f}", f"{batch_ms:.3f}", f"{one_ms:.3f}", f"{single_ms / batch_ms:.2f}"]],
    )

    with tempfile.TemporaryDirectory() as tmp:
        sliced = _slice(Path(tmp) / "slice.parquet")
        for size in (1, 32):  # grids into the cache, torch imported, both paths run once
            _eval_run(sliced, size, Path(tmp) / f"warm{size}.json", per_scene=1)
        runs: dict[int, list[tuple[float, float, list]]] = {1: [], 32: []}
        for r in range(REPEATS):
            for size in (1, 32):
                runs[size].append(_eval_run(sliced, size, Path(tmp) / f"run{size}-{r}.json"))
    reference = runs[1][0][2]
    same = "yes" if all(run[2] == reference for size in runs for run in runs[size]) else "NO"
    n = len(reference)
    table = []
    for k, what in ((0, "wall"), (1, "CPU")):
        single, batched = (statistics.median(run[k] for run in runs[size]) for size in (1, 32))
        table.append(
            [
                f"episodes / {what} s",
                f"{n / single:.2f} ({single:.1f} s)",
                f"{n / batched:.2f} ({batched:.1f} s)",
                f"{single / batched:.2f}",
                same,
            ]
        )
    print_table(
        f"evaluate --policy sos (with its memory), {EVAL_SCENES} test scenes x "
        f"{EVAL_EPISODES_PER_SCENE} episodes x 3 modes = {n} rows, --workers 1 (grids cached), "
        f"median of {REPEATS} interleaved runs",
        ["", "per episode (batch_size=1)", "act_batch (32)", "speed-up", "same rows"],
        table,
    )


if __name__ == "__main__":
    main()
