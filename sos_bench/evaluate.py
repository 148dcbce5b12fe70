"""The evaluation runner: a policy over an episode set in one or more collision modes.

Episodes are sharded by scene across an executor (local processes or Ray,
``sos_bench.executors``). Episode i of the file (in file order) gets the policy seed
``SeedSequence(seed).spawn(n_episodes)[i]`` (first 64-bit word >> 1), the same in every mode, so
results depend on neither the number of workers nor the executor. The driver reads the episode
set (a file or a folder) and hands every shard its scene's episodes. Each finished (mode, episode)
row is written, atomically, under ``<out>.parts/``: at once by a local worker, by the driver when
a Ray task returns its scene's rows. A rerun with the same arguments skips them. The results file
(schema in docs/spec.md) is written last, atomically.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__
from .cache import CacheSettings
from .errors import PolicyError, SosBenchError
from .io_utils import atomic_write_text
from .modes import Mode
from .seeds import spawn_seeds
from .sim import MAX_STEPS, EpisodeSim

MODES = Mode.values()
RESULTS_SCHEMA_VERSION = "1"
ROW_KEYS = ("episode_id", "scene_id", "mode", "success", "spl", "soft_spl", "path_length",
            "steps", "collisions", "outcome")


@dataclass(frozen=True)
class EvaluationRequest:
    policy: str
    policy_args: dict
    episodes: Path
    modes: tuple
    seed: int = 0
    trajectories: bool = False
    step_timeout: float | None = None
    max_steps: int = MAX_STEPS
    scenes_dir: str | None = None
    max_episodes_per_scene: int | None = None
    """Evaluate only the first N episodes (file order) of each scene (quick runs, the demo)."""
    cache: CacheSettings | None = None
    """The grid cache; not part of the key (it never changes a result). None: from_env()."""

    def key(self, episodes_sha256: str, policy_sha256: str | None = None) -> str:
        data = {"policy": self.policy, "args": self.policy_args, "episodes": episodes_sha256,
                "policy_sha256": policy_sha256,
                "seed": self.seed, "max_steps": self.max_steps, "version": __version__,
                "limit": self.max_episodes_per_scene}
        return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def git_hash() -> str | None:
    root = Path(__file__).resolve().parents[1]
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


class _StepTimeout(Exception):
    pass


def _call_with_timeout(fn, arg, timeout: float | None):
    if not timeout:
        return fn(arg)

    def on_alarm(signum, frame):
        raise _StepTimeout

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        return fn(arg)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def run_episode(context, loaded, episode, mode: str, seed: int, *, goal_field=None,
                step_timeout=None, max_steps: int = MAX_STEPS,
                keep_trajectory: bool = False) -> dict:
    """One episode of one policy in one mode; returns its results row (and trajectory)."""
    from .metrics import soft_spl, spl
    from .policies import PrivilegedInfo

    sim = EpisodeSim(context, episode, mode, depth_resolution=loaded.depth_resolution,
                     max_steps=max_steps, policy_name=loaded.id)
    policy = loaded.policy
    where = f"policy {loaded.id!r}, episode {episode.episode_id!r}"
    try:
        policy.reset(seed=seed)
    except Exception as err:
        raise PolicyError(f"{where}: reset() raised {type(err).__name__}: {err}") from None
    obs = sim.reset()
    done = sim.outcome is not None
    while not done:
        if loaded.privileged:
            obs["privileged"] = PrivilegedInfo(pose=sim.pose.copy(), episode=episode,
                                               grid=context.grid)
        try:
            action = _call_with_timeout(policy.act, obs, step_timeout)
        except _StepTimeout:
            raise PolicyError(f"{where}, step {sim.steps}: act() did not return within "
                              f"{step_timeout} s (--step-timeout)") from None
        except Exception as err:
            raise PolicyError(f"{where}, step {sim.steps}: act() raised "
                              f"{type(err).__name__}: {err}") from None
        obs, done, _ = sim.step(action)
    l = float(episode.inspection_path_length)
    p = float(sim.path_length)
    row = {"episode_id": episode.episode_id, "scene_id": episode.scene_id, "mode": mode,
           "success": bool(sim.success),
           "spl": float(spl(np.array([sim.success]), np.array([l]), np.array([p]))[0]),
           "soft_spl": None, "path_length": p, "steps": int(sim.steps),
           "collisions": int(sim.collisions), "outcome": sim.outcome.value}
    if goal_field is not None:
        d0 = _field_at(context.grid, goal_field, episode.start_position[:2])
        d1 = 0.0 if sim.success else _field_at(context.grid, goal_field, sim.pose[:2])
        row["soft_spl"] = float(soft_spl(np.array([d1]), np.array([d0]), np.array([p]))[0])
    if keep_trajectory:
        row["trajectory"] = np.asarray(sim.trajectory, dtype=float).tolist()
    return row


def _field_at(grid, field, xy) -> float:
    (r,), (c,) = grid.world_to_cell(np.asarray(xy, float).reshape(1, 2))
    value = float(field[r, c])
    if np.isfinite(value):
        return value
    finite = np.isfinite(field)
    rows, cols = np.nonzero(finite)
    centres = grid.cell_centers(rows, cols)
    k = int(np.argmin(np.hypot(*(centres - np.asarray(xy, float)).T)))
    return float(field[rows[k], cols[k]] + np.hypot(*(centres[k] - np.asarray(xy, float))))


def _part_path(parts_dir: Path, mode: str, index: int) -> Path:
    return parts_dir / f"{mode}-{index:06d}.json"


def evaluate_scene(request: EvaluationRequest, meta, scene_id: str, items, on_row=None
                   ) -> list[tuple[int, str, dict]]:
    """Evaluate one scene's episodes. items: ``(file index, episode row, policy seed, modes)``
    for every episode with rows to compute (episode rows as ``Episode.to_row`` / the table give
    them). Returns ``(index, mode, results row)`` for each; ``on_row`` gets each as it is done."""
    from .context import SceneContext
    from .episodes import Episode
    from .episodes.resolve import load_episode_scene
    from .geodesics import distance_field
    from .policies import load_policy
    from .visibility import candidate_set

    if not items:
        return []
    scene = load_episode_scene(meta, scene_id, scenes_dir=request.scenes_dir)
    cache = request.cache if request.cache is not None else CacheSettings.from_env()
    context = SceneContext.from_scene(scene, meta.spec, cache=cache)
    loaded = load_policy(request.policy, request.policy_args)
    done = []
    for i, row, seed, modes in items:
        ep = Episode.from_row(row)
        G = candidate_set(context.grid, context.caster, ep.target_position, meta.spec)
        field = distance_field(context.grid, G)
        for mode in modes:
            result = run_episode(context, loaded, ep, mode, seed, goal_field=field,
                                 step_timeout=request.step_timeout, max_steps=request.max_steps,
                                 keep_trajectory=request.trajectories)
            if on_row is not None:
                on_row(i, mode, result)
            done.append((i, mode, result))
    return done


def _scene_to_parts(request, meta, scene_id, items, parts_dir: Path) -> int:
    """A worker that sees the driver's files: write each row's part as soon as it is done."""
    def write(i, mode, row):
        atomic_write_text(_part_path(parts_dir, mode, i), json.dumps(row))

    return len(evaluate_scene(request, meta, scene_id, items, on_row=write))


def _scene_rows(request, meta, scene_id, items) -> list:
    """A worker that may not see the driver's files (Ray): the rows, by value."""
    return evaluate_scene(request, meta, scene_id, items)


def evaluate(request: EvaluationRequest, out: Path, *, workers: int | None = None,
             executor=None, progress: bool = True) -> dict:
    """Run the request and write the results JSON to ``out``; returns the results dict.

    executor: a ``sos_bench.executors`` executor (default: ``LocalExecutor(workers)``).
    """
    import dataclasses

    from tqdm import tqdm

    from .episodes import read_episodes_table
    from .episodes.io import episodes_from_rows, episodes_sha256
    from .executors import LocalExecutor
    from .metrics import aggregate, per_scene
    from .policies import load_policy

    out = Path(out)
    if executor is None:
        executor = LocalExecutor(workers)
    elif workers is not None:
        raise ValueError("give workers or executor, not both")
    if request.cache is None:  # resolved here, in the driver, for every worker
        request = dataclasses.replace(request, cache=CacheSettings.from_env())
    table, meta = read_episodes_table(request.episodes)
    table_rows = table.to_pylist()
    episodes = episodes_from_rows(table_rows, request.episodes)
    sha = episodes_sha256(request.episodes)
    loaded = load_policy(request.policy, request.policy_args)  # fail early, in this process
    seeds = spawn_seeds(request.seed, len(episodes))
    parts_dir = out.with_name(out.name + ".parts")
    parts_dir.mkdir(parents=True, exist_ok=True)
    key_file = parts_dir / "run.json"
    key = request.key(sha, loaded.sha256)
    if key_file.exists() and json.loads(key_file.read_text()).get("key") != key:
        raise SosBenchError(f"{parts_dir} holds the unfinished rows of a different run (other "
                            "policy, policy code or weights, arguments, episodes or seed); delete it or choose another "
                            "--out")
    atomic_write_text(key_file, json.dumps({"key": key}))

    by_scene: dict[str, list[int]] = {}
    for i, ep in enumerate(episodes):
        by_scene.setdefault(ep.scene_id, []).append(i)
    if request.max_episodes_per_scene:
        by_scene = {s: idx[:request.max_episodes_per_scene] for s, idx in by_scene.items()}
    selected = sorted(i for idx in by_scene.values() for i in idx)
    total = len(selected) * len(request.modes)
    shards = []
    for scene_id, idx in by_scene.items():
        items = []
        for i in idx:
            modes = tuple(m for m in request.modes if not _part_path(parts_dir, m, i).exists())
            if modes:
                items.append((i, table_rows[i], seeds[i], modes))
        if items:
            shards.append((scene_id, items))
    done = total - sum(len(modes) for _, items in shards for *_, modes in items)
    bar = tqdm(total=total, initial=done, unit="episode", desc=f"evaluating {request.policy}",
               disable=not progress)
    try:
        if executor.shares_filesystem:
            for _, count in executor.map_unordered(
                    _scene_to_parts, [(request, meta, s, items, parts_dir) for s, items in shards]):
                bar.update(count)
        else:
            for _, rows in executor.map_unordered(
                    _scene_rows, [(request, meta, s, items) for s, items in shards]):
                for i, mode, row in rows:
                    atomic_write_text(_part_path(parts_dir, mode, i), json.dumps(row))
                bar.update(len(rows))
    finally:
        bar.close()

    rows, trajectories = [], []
    for mode in request.modes:
        for i in selected:
            row = json.loads(_part_path(parts_dir, mode, i).read_text())
            traj = row.pop("trajectory", None)
            if traj is not None:
                trajectories.append((row["episode_id"], mode, traj))
            rows.append(row)
    results = {
        "results_schema_version": RESULTS_SCHEMA_VERSION,
        "sos_bench_version": __version__,
        "git_hash": git_hash(),
        "episodes_file": str(request.episodes),
        "episodes_sha256": sha,
        "episodes_requested": len(episodes),
        "episodes_evaluated": len({r["episode_id"] for r in rows}),
        "dataset": ({"name": meta.generator.get("dataset"), "split": meta.generator.get("split"),
                     "schema_version": meta.schema_version}
                    if meta.generator.get("dataset") else None),
        "spec": meta.spec.to_dict(),
        "policy": loaded.describe(),
        "privileged": loaded.privileged,
        "seed": request.seed,
        "max_steps": request.max_steps,
        "max_episodes_per_scene": request.max_episodes_per_scene,
        "modes": {},
        "per_scene": {},
        "episodes": rows,
    }
    for mode in request.modes:
        mode_rows = [r for r in rows if r["mode"] == mode]
        results["modes"][mode] = aggregate(mode_rows, seed=request.seed)
        results["per_scene"][mode] = per_scene(mode_rows, seed=request.seed)
    if trajectories:
        results["trajectories_file"] = str(write_trajectories(out, trajectories).name)
    atomic_write_text(out, json.dumps(results, indent=1, sort_keys=False) + "\n")
    shutil.rmtree(parts_dir, ignore_errors=True)
    return results


def write_trajectories(out: Path, trajectories) -> Path:
    """The sibling Parquet `<out stem>.trajectories.parquet`: episode_id, mode, poses [K, 3]."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from .io_utils import atomic_path

    path = out.with_name(out.stem + ".trajectories.parquet")
    table = pa.table({
        "episode_id": pa.array([t[0] for t in trajectories], pa.string()),
        "mode": pa.array([t[1] for t in trajectories], pa.string()),
        "poses": pa.array([t[2] for t in trajectories], pa.list_(pa.list_(pa.float64(), 3))),
    })
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")
    return path


def read_trajectories(path) -> dict:
    """{(episode_id, mode): float64 [K, 3] poses} from a trajectories Parquet file."""
    import pyarrow.parquet as pq

    table = pq.read_table(path).to_pylist()
    return {(r["episode_id"], r["mode"]): np.asarray(r["poses"], dtype=float) for r in table}
