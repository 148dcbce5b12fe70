"""Generating an episode set: scenes sharded across an executor, resumable, atomic, deterministic.

Scene i of the list samples its episodes from ``SeedSequence(seed).spawn(n_scenes)[i]``, so the
output depends on the seed and the scene list only, never on the number of workers or the
executor (local processes or Ray, ``sos_bench.executors``). The run is resumable
(``executors.run_resumable``): each finished scene is a part ``<out>.parts/<i>.parquet`` that
records the key of everything that decides its contents, and a rerun with the same arguments
reuses those parts. The output is written last, in scene order, atomically, and the parts
folder is removed: one Parquet file when ``out`` ends in
``.parquet``, else a folder of one file per scene (``episodes/io.py``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np

from .. import __version__
from ..cache import CacheSettings, cached_grid
from ..errors import SosBenchError
from ..executors import Executor, PartsFolder, Shard, resolve_cache, run_resumable
from ..scenes import DEFAULT_CEILING, load_scene, parse_ceiling
from ..spec import DEFAULT_SPEC, Spec
from .io import (
    EPISODE_OUTPUT,
    check_episode_folder_target,
    episodes_to_bytes,
    read_episodes,
    read_episodes_metadata,
    write_episode_folder,
    write_episodes,
)
from .sampling import REJECTION_RULES, SamplingParameters, sample_scene_episodes
from .schema import Episode, EpisodeSetMetadata
from .tour_sampling import TourSamplingParameters, sample_scene_tours
from .tour_schema import TourEpisode

T = TypeVar("T")


DEFAULT_EPISODES_PER_SCENE = 10
"""Episodes per scene of a scene list given without a dataset recipe (a recipe has its own)."""
DEFAULT_SEED = 0
"""Root seed of a scene list given without a dataset recipe."""
DEFAULT_SPLIT = "custom"
"""Split name recorded for a scene list given without a dataset recipe."""


@dataclass(frozen=True)
class SceneJob:
    index: int
    scene: str
    """The SCENE argument, as load_scene takes it."""
    episodes: int
    split: str
    sequence: np.random.SeedSequence
    params: SamplingParameters | TourSamplingParameters
    """Single-target sampling, or tour sampling (the scene's episodes are tour episodes)."""
    spec: Spec
    up: str | None = None
    floor_height: float | None = None
    ceiling: str = DEFAULT_CEILING
    """The ``ceiling`` option of load_scene ('auto', 'none' or a height), as text."""
    cache: CacheSettings | None = None
    """How to get the scene's grid (the derived-data cache); not part of the key: it never
    changes the output. None: ``CacheSettings.from_env()`` where the job runs."""
    source: str | None = None
    """What the metadata records as the scene's source when it is not ``scene``: a portable
    name (a recipe's entry, a path below its scenes root; load_episode_scene resolves it
    through the scene roots), never the path the scene has on this machine."""

    @property
    def recorded_source(self) -> str:
        return self.source if self.source is not None else self.scene

    def key(self) -> str:
        data = {
            "scene": self.recorded_source,
            "episodes": self.episodes,
            "split": self.split,
            "entropy": str(self.sequence.entropy),
            "spawn_key": list(self.sequence.spawn_key),
            "params": self.params.to_dict(),
            "spec": self.spec.to_dict(),
            "up": self.up,
            "floor_height": self.floor_height,
            "version": __version__,
        }
        if self.ceiling != DEFAULT_CEILING:  # keys of jobs with the default stay as they were
            data["ceiling"] = self.ceiling
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class GenerationReport:
    episodes: int
    scenes: int
    reused_scenes: int
    rejections: dict
    """rule -> count over all scenes."""


def scene_jobs(
    scenes: list[str],
    episodes_per_scene: int,
    seed: int,
    split: str,
    params: SamplingParameters | TourSamplingParameters,
    spec: Spec = DEFAULT_SPEC,
    *,
    up: str | None = None,
    floor_height: float | None = None,
    ceiling: str = DEFAULT_CEILING,
    sources: list[str] | None = None,
) -> list[SceneJob]:
    """One job per scene; ``sources``: the portable names to record, parallel to ``scenes``
    (a recipe split's ``sources``), else the SCENE arguments are recorded as given."""
    sequences = np.random.SeedSequence(seed).spawn(len(scenes))
    ceiling = parse_ceiling(ceiling).text
    names = list(sources) if sources is not None else [None] * len(scenes)
    if len(names) != len(scenes):
        raise ValueError(f"{len(names)} sources for {len(scenes)} scenes")
    return [
        SceneJob(
            i,
            s,
            episodes_per_scene,
            split,
            seq,
            params,
            spec,
            up,
            floor_height,
            ceiling,
            source=None if name == s else name,
        )
        for i, (s, seq, name) in enumerate(zip(scenes, sequences, names, strict=True))
    ]


def scene_part_bytes(job: SceneJob) -> bytes:
    """Sample one scene's episodes; the Parquet bytes of its part file."""
    scene = load_scene(
        job.scene, up=job.up, floor_height=job.floor_height, spec=job.spec, ceiling=job.ceiling
    )
    grid = cached_grid(scene, job.spec, settings=job.cache)
    episodes: list[Episode] | list[TourEpisode]
    if isinstance(job.params, TourSamplingParameters):
        episodes, rejections = sample_scene_tours(
            scene, grid, job.episodes, job.sequence, job.split, job.params, job.spec
        )
    else:
        episodes, rejections = sample_scene_episodes(
            scene, grid, job.episodes, job.sequence, job.split, job.params, job.spec
        )
    meta = EpisodeSetMetadata(
        spec=job.spec,
        generator={"job_key": job.key(), "rejections": rejections},
        scenes={scene.scene_id: scene_entry(job, scene.sha256)},
    )
    return episodes_to_bytes(episodes, meta)


def scene_entry(job: SceneJob, sha256: str) -> dict:
    """The metadata entry of a job's scene: its source and sha256, and its ceiling option when
    not the default (so that it is loaded again the same way: episodes.resolve)."""
    entry = {"source": job.recorded_source, "sha256": sha256}
    if job.ceiling != DEFAULT_CEILING:
        entry["ceiling"] = job.ceiling
    return entry


def _part_name(job: SceneJob) -> str:
    return f"{job.index:05d}.parquet"


def _part_key(part: Path) -> str | None:
    """The job key a part records, or None when it is not a readable part."""
    if not part.exists():
        return None
    try:
        return read_episodes_metadata(part).generator.get("job_key")
    except SosBenchError:
        return None


def run_key(jobs: list[SceneJob]) -> str:
    """The key of a whole run: its jobs' keys, in order (what decides every part)."""
    return hashlib.sha256(json.dumps([job.key() for job in jobs]).encode()).hexdigest()


def generate_episode_set(
    jobs: list[SceneJob],
    out: Path,
    *,
    workers: int | None = None,
    executor: Executor | None = None,
    cache: CacheSettings | None = None,
    generator_info: dict | None = None,
    progress: bool = True,
    partitioned: bool | None = None,
    restart: bool = False,
) -> GenerationReport:
    """Run the jobs and write the episode set to ``out``; returns counts and rejections.

    executor: a ``sos_bench.executors`` executor (default: ``LocalExecutor(workers)``).
    cache: the grid cache settings for jobs that carry none (default: ``from_env()`` here, in
    the driver, so a SOS_BENCH_CACHE set here is used by every worker).
    partitioned: write a folder of one file per scene; default: unless ``out`` ends in
    ``.parquet``. The files hold exactly the episodes of the single file, in the same order.
    restart: discard the finished scenes under ``<out>.parts/`` (of this run or another).
    """
    out = Path(out)
    if partitioned is None:
        partitioned = out.suffix.lower() != ".parquet"
    cache = resolve_cache(cache)
    jobs = [job if job.cache is not None else dataclasses.replace(job, cache=cache) for job in jobs]
    reused = [0]

    def plan(folder: PartsFolder) -> list[Shard]:
        todo = [
            Shard((job,)) for job in jobs if _part_key(folder.part(_part_name(job))) != job.key()
        ]
        reused[0] = len(jobs) - len(todo)
        return todo

    def merge(folder: PartsFolder) -> GenerationReport:
        return _merge_parts(jobs, folder, out, partitioned, generator_info, reused[0])

    if partitioned:
        check_episode_folder_target(out)  # before any sampling
    return run_resumable(
        out,
        run_key(jobs),
        plan,
        _scene_shard,
        merge,
        total=len(jobs),
        executor=executor,
        workers=workers,
        progress=progress,
        description="generating",
        unit="scene",
        folder_output=partitioned,
        replaces=None if partitioned else EPISODE_OUTPUT,
        restart=restart,
    )


def _merge_parts(
    jobs: list[SceneJob],
    folder: PartsFolder,
    out: Path,
    partitioned: bool,
    generator_info: dict | None,
    reused: int,
) -> GenerationReport:
    """Write the episode set from the parts, in scene order; refuse a part of another job."""
    parts = [folder.part(_part_name(job)) for job in jobs]
    scenes: dict[str, dict] = {}
    tours = bool(jobs) and isinstance(jobs[0].params, TourSamplingParameters)
    totals = {r: 0 for r in (jobs[0].params.rejection_rules if tours else REJECTION_RULES)}
    per_scene: dict[str, dict] = {}
    scene_ids = []
    # metadata only: one scene's episodes in memory at a time
    for job, part in zip(jobs, parts, strict=True):
        meta = read_episodes_metadata(part)
        if meta.generator.get("job_key") != job.key():
            raise folder.foreign_part(part.name)
        ((scene_id, entry),) = meta.scenes.items()
        if scene_id in scenes:
            raise SosBenchError(
                f"scene id {scene_id!r} comes from two scenes "
                f"({scenes[scene_id]['source']} and {entry['source']}); "
                "scene ids must be unique within an episode set"
            )
        scenes[scene_id] = entry
        scene_ids.append(scene_id)
        per_scene[scene_id] = meta.generator["rejections"]
        for rule, n in meta.generator["rejections"].items():
            totals[rule] = totals.get(rule, 0) + n
    first = jobs[0] if jobs else None
    generator = dict(generator_info or {})
    generator.update(
        {
            "sampling": first.params.to_dict() if first else {},
            "episodes_per_scene": first.episodes if first else 0,
            "rejections": per_scene,
        }
    )
    spec = first.spec if first else DEFAULT_SPEC
    written = [0]

    def scene_parts() -> Iterator[tuple[list[Episode | TourEpisode], EpisodeSetMetadata]]:
        for scene_id, part in zip(scene_ids, parts, strict=True):
            eps, _ = read_episodes(part)
            written[0] += len(eps)
            yield (
                eps,
                EpisodeSetMetadata(
                    spec=spec,
                    scenes={scene_id: scenes[scene_id]},
                    generator={**generator, "rejections": {scene_id: per_scene[scene_id]}},
                ),
            )

    if partitioned:  # streamed: a folder of any size needs memory for one scene only
        write_episode_folder(out, scene_parts(), count=len(jobs))
    else:
        episodes = [e for eps, _ in scene_parts() for e in eps]
        write_episodes(
            out, episodes, EpisodeSetMetadata(spec=spec, generator=generator, scenes=scenes)
        )
    return GenerationReport(
        episodes=written[0], scenes=len(jobs), reused_scenes=reused, rejections=totals
    )


def _reporting(fn: Callable[..., T], job: SceneJob, *args: object) -> T:
    try:
        return fn(job, *args)
    except SosBenchError:
        raise
    except Exception as err:  # keep the scene in the message; the traceback is not for users
        raise SosBenchError(f"{job.scene}: generation failed: {type(err).__name__}: {err}") from err


def _scene_shard(job: SceneJob, emit: Callable[[str, bytes], None]) -> None:
    """One shard of a run: sample one scene; its part records the job's key."""
    emit(_part_name(job), _reporting(scene_part_bytes, job))
