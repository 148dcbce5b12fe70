"""Generating an episode set: scenes sharded across processes, resumable, atomic, deterministic.

Scene i of the list samples its episodes from ``SeedSequence(seed).spawn(n_scenes)[i]``, so the
output depends on the seed and the scene list only, never on the number of workers. Each
finished scene is written at once to ``<out>.parts/<i>.parquet`` (atomically, with a key of
everything that decides its contents); a rerun with the same arguments reuses those parts.
The episode file is written last, atomically, and the parts folder is removed.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import SosBenchError
from ..spec import DEFAULT_SPEC, Spec
from .io import read_episodes, write_episodes
from .sampling import REJECTION_RULES, SamplingParameters, sample_scene_episodes
from .schema import EpisodeSetMetadata


@dataclass(frozen=True)
class SceneJob:
    index: int
    scene: str
    """The SCENE argument, as load_scene takes it."""
    episodes: int
    split: str
    sequence: np.random.SeedSequence
    params: SamplingParameters
    spec: Spec
    up: str | None = None
    floor_height: float | None = None

    def key(self) -> str:
        data = {"scene": self.scene, "episodes": self.episodes, "split": self.split,
                "entropy": str(self.sequence.entropy), "spawn_key": list(self.sequence.spawn_key),
                "params": self.params.to_dict(), "spec": self.spec.to_dict(), "up": self.up,
                "floor_height": self.floor_height, "version": __version__}
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class GenerationReport:
    episodes: int
    scenes: int
    reused_scenes: int
    rejections: dict
    """rule -> count over all scenes."""


def scene_jobs(scenes: list[str], episodes_per_scene: int, seed: int, split: str,
               params: SamplingParameters, spec: Spec = DEFAULT_SPEC, *, up=None,
               floor_height=None) -> list[SceneJob]:
    sequences = np.random.SeedSequence(seed).spawn(len(scenes))
    return [SceneJob(i, s, episodes_per_scene, split, seq, params, spec, up, floor_height)
            for i, (s, seq) in enumerate(zip(scenes, sequences))]


def run_scene_job(job: SceneJob, part_path: Path) -> None:
    """Sample one scene's episodes and write them to part_path (atomically)."""
    from ..grid import compute_grid
    from ..scenes import load_scene

    scene = load_scene(job.scene, up=job.up, floor_height=job.floor_height, spec=job.spec)
    grid = compute_grid(scene, job.spec)
    episodes, rejections = sample_scene_episodes(scene, grid, job.episodes, job.sequence,
                                                 job.split, job.params, job.spec)
    meta = EpisodeSetMetadata(spec=job.spec, generator={"job_key": job.key(),
                                                        "rejections": rejections},
                              scenes={scene.scene_id: {"source": job.scene,
                                                       "sha256": scene.sha256}})
    write_episodes(part_path, episodes, meta)


def _part_done(job: SceneJob, part: Path) -> bool:
    if not part.exists():
        return False
    try:
        _, meta = read_episodes(part)
    except SosBenchError:
        return False
    return meta.generator.get("job_key") == job.key()


def generate_episode_set(jobs: list[SceneJob], out: Path, *, workers: int | None = None,
                         generator_info: dict | None = None, progress: bool = True
                         ) -> GenerationReport:
    """Run the jobs and write the episode set to ``out``; returns counts and rejections."""
    from tqdm import tqdm

    out = Path(out)
    parts_dir = out.with_name(out.name + ".parts")
    parts_dir.mkdir(parents=True, exist_ok=True)
    parts = [parts_dir / f"{job.index:05d}.parquet" for job in jobs]
    todo = [(job, part) for job, part in zip(jobs, parts) if not _part_done(job, part)]
    reused = len(jobs) - len(todo)
    workers = max(1, min(workers or os.cpu_count() or 1, len(todo) or 1))
    bar = tqdm(total=len(jobs), initial=reused, unit="scene", desc="generating",
               disable=not progress)
    try:
        if workers == 1:
            for job, part in todo:
                _run_reporting(job, part)
                bar.update(1)
        else:
            import multiprocessing

            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                futures = [pool.submit(_run_reporting, job, part) for job, part in todo]
                try:
                    for fut in futures:
                        fut.result()
                        bar.update(1)
                except BaseException:
                    for f in futures:
                        f.cancel()
                    raise
    finally:
        bar.close()

    episodes, scenes, totals, per_scene = [], {}, {r: 0 for r in REJECTION_RULES}, {}
    for job, part in zip(jobs, parts):
        eps, meta = read_episodes(part)
        (scene_id, entry), = meta.scenes.items()
        if scene_id in scenes:
            raise SosBenchError(f"scene id {scene_id!r} comes from two scenes "
                                f"({scenes[scene_id]['source']} and {entry['source']}); "
                                "scene ids must be unique within an episode set")
        scenes[scene_id] = entry
        episodes.extend(eps)
        per_scene[scene_id] = meta.generator["rejections"]
        for rule, n in meta.generator["rejections"].items():
            totals[rule] = totals.get(rule, 0) + n
    first = jobs[0] if jobs else None
    generator = dict(generator_info or {})
    generator.update({
        "sampling": first.params.to_dict() if first else {},
        "episodes_per_scene": first.episodes if first else 0,
        "rejections": per_scene,
    })
    spec = first.spec if first else DEFAULT_SPEC
    write_episodes(out, episodes, EpisodeSetMetadata(spec=spec, generator=generator,
                                                     scenes=scenes))
    shutil.rmtree(parts_dir, ignore_errors=True)
    return GenerationReport(episodes=len(episodes), scenes=len(jobs), reused_scenes=reused,
                            rejections=totals)


def _run_reporting(job: SceneJob, part: Path) -> None:
    try:
        run_scene_job(job, part)
    except SosBenchError:
        raise
    except Exception as err:  # keep the scene in the message; the traceback is not for users
        raise SosBenchError(f"{job.scene}: generation failed: {type(err).__name__}: {err}") from err
