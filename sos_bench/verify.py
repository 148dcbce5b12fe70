"""``sos-bench verify``: show that a results file's rows, or an episode file's ground truth, come
out of this code again.

- ``verify_results_file``: re-run the recorded policy (its name, arguments, seed, step limit and
  conditions, as the file records them) on all recorded episodes or a seeded sample of them, and
  compare every row field by field, exactly. ``leaderboard --check`` shows that a table is the one
  its rows give; this shows that the rows are the ones the policy gives.
- ``verify_episode_file``: recompute the ground truth of all episodes or a seeded sample from
  their start and target(s) (the generator's own functions; tour files too) and compare every
  stored field exactly.

Both return a ``Verification``; the first difference is reported as a ``Mismatch`` naming the
episode, the mode (results) and the field. The comparison is one pure function,
``first_mismatch``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .episodes.schema import EPISODE_SCHEMA
from .episodes.tour_schema import TOUR_EPISODE_SCHEMA, TourEpisode
from .errors import SosBenchError

__all__ = [
    "Mismatch",
    "Verification",
    "VerifyError",
    "first_mismatch",
    "sample_indices",
    "verify_episode_file",
    "verify_results_file",
]


class VerifyError(SosBenchError):
    """What ``verify`` was given cannot be checked (the episode file evaluated is not found or is
    another one, a results file of a policy that cannot be loaded here, ...)."""


@dataclass(frozen=True)
class Mismatch:
    """The first difference found: ``field`` of ``episode_id`` (in ``mode``, for results)."""

    episode_id: str
    field: str
    recorded: Any
    recomputed: Any
    mode: str | None = None

    def describe(self) -> str:
        where = f"episode {self.episode_id!r}" + (f" mode {self.mode}" if self.mode else "")
        return (
            f"{where}: {self.field} is {self.recorded!r} in the file but "
            f"{self.recomputed!r} when recomputed"
        )


@dataclass(frozen=True)
class Verification:
    """What was checked and the first mismatch, if any."""

    path: Path
    checked: int
    """Rows (results: episode and mode) or episodes (episode files) recomputed."""
    total: int
    """Rows or episodes the file holds."""
    mismatch: Mismatch | None
    notes: tuple[str, ...] = ()
    """Things worth knowing that do not fail the check (e.g. the policy's code changed)."""

    @property
    def ok(self) -> bool:
        return self.mismatch is None

    def summary(self) -> str:
        what = "rows" if self.path.suffix == ".json" else "episodes"
        if self.mismatch is None:
            return f"{self.path}: {self.checked} of {self.total} {what} recomputed, all identical"
        return f"{self.path}: {self.mismatch.describe()}"


def sample_indices(count: int, fraction: float, seed: int) -> list[int]:
    """A seeded sample of ``ceil(fraction * count)`` indices of ``range(count)``, sorted
    (all of them for ``fraction`` 1). ``fraction`` in (0, 1]."""
    if not 0 < fraction <= 1:
        raise VerifyError(f"--sample {fraction!r}: expected a fraction in (0, 1]")
    size = min(count, math.ceil(fraction * count))
    if size >= count:
        return list(range(count))
    rng = np.random.default_rng(seed)
    return sorted(int(i) for i in rng.choice(count, size=size, replace=False))


def _plain(value: Any) -> Any:
    """JSON's view of a value (what a results file stores): tuples as lists, numpy as Python."""
    return json.loads(json.dumps(value, default=_numpy_default))


def _numpy_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def first_mismatch(
    recorded: Iterable[Mapping[str, Any]],
    recomputed: Mapping[tuple[str, str | None], Mapping[str, Any]],
    *,
    fields: Sequence[str],
    with_mode: bool,
) -> Mismatch | None:
    """The first field, in the order of ``recorded`` and of ``fields``, where a recorded row
    differs from the recomputed row of the same key ((episode_id, mode), or (episode_id, None)
    without modes). Values are compared as JSON stores them, exactly (floats to the last bit).
    A recorded row without a recomputed one is a mismatch of the field ``(row)``."""
    for row in recorded:
        key = (str(row["episode_id"]), str(row["mode"]) if with_mode else None)
        other = recomputed.get(key)
        if other is None:
            return Mismatch(key[0], "(row)", "present", "missing", key[1])
        for name in fields:
            a, b = _plain(row.get(name)), _plain(other.get(name))
            if a != b:
                return Mismatch(key[0], name, a, b, key[1])
    return None


# --------------------------------------------------------------------------------------------
# results files


def _episodes_of(results: Mapping[str, Any], path: Path, episodes: str | Path | None) -> Path:
    """The episode file a results file was evaluated on: ``episodes`` if given, else the
    committed split its dataset names (checked against the recipe's pin), else the recorded
    path as given or beside the results file; its sha256 must be the recorded one."""
    from .datasets import load_recipe
    from .episodes.io import episodes_sha256

    recorded_sha = results.get("episodes_sha256")
    candidates: list[Path] = []
    if episodes is not None:
        candidates.append(Path(episodes))
    else:
        dataset = results.get("dataset") or {}
        if dataset.get("name") and dataset.get("split"):
            candidates.append(load_recipe(dataset["name"]).split(dataset["split"]).committed_file())
        name = results.get("episodes_file")
        if name:
            candidates += [Path(name), path.parent / name]
    for candidate in dict.fromkeys(candidates):
        if candidate.exists():
            digest = episodes_sha256(candidate)
            if digest == recorded_sha:
                return candidate
            if episodes is not None:
                raise VerifyError(
                    f"{candidate}: its sha256 {digest[:12]}... is not the episode set "
                    f"{path} was evaluated on ({str(recorded_sha)[:12]}...)"
                )
    raise VerifyError(
        f"{path}: the episode set it was evaluated on ({results.get('episodes_file')!r}, sha256 "
        f"{str(recorded_sha)[:12]}...) is not found; pass it with --episodes FILE"
    )


def verify_results_file(
    path: str | Path,
    *,
    episodes: str | Path | None = None,
    sample: float = 1.0,
    sample_seed: int = 0,
    scenes_dir: str | None = None,
    progress: bool = False,
    contexts: dict[tuple[str, str, str | None], Any] | None = None,
) -> Verification:
    """Re-run the recorded policy on the recorded episodes (all, or a seeded sample of
    ``sample``, the same episodes in every mode) and compare the rows exactly.

    The file is first read as ``leaderboard`` reads it (aggregates recomputed from the rows, a
    built-in policy's identity checked). Raises VerifyError (or ResultsError, SchemaError) when
    the run cannot be reproduced here at all. contexts: scene contexts (``SceneContext``) by
    (episode set sha256, scene id, scenes_dir), read and filled, so that the results files of
    one table, evaluated on one episode set, load each scene once (a context never changes a
    row: the scene, its grid and caster as ``evaluate`` builds them)."""
    from tqdm import tqdm

    from .cache import CacheSettings
    from .conditions import Conditions
    from .episodes import read_episodes_table
    from .evaluate import EvaluationRequest, evaluate_scene, scene_context
    from .policies import load_policy
    from .results import Results, row_keys, verify_results
    from .seeds import spawn_seeds

    path = Path(path)
    results = Results.load(path).data
    verify_results(results, str(path))
    episodes_path = _episodes_of(results, path, episodes)
    policy = results["policy"]
    notes = []
    loaded = load_policy(policy["id"], policy.get("args") or {})
    if loaded.sha256 != policy.get("sha256"):
        notes.append(
            f"the policy's code or weights differ from those recorded (sha256 "
            f"{str(policy.get('sha256'))[:12]}... recorded, {str(loaded.sha256)[:12]}... here); "
            "the rows are compared all the same"
        )
    if bool(loaded.privileged) != bool(results.get("privileged")):
        raise VerifyError(
            f"{path}: privileged is {results.get('privileged')!r}, but {policy['id']!r} loads as "
            f"{'privileged' if loaded.privileged else 'not privileged'}"
        )
    modes = tuple(results["modes"])
    request = EvaluationRequest(
        policy=policy["id"],
        policy_args=dict(policy.get("args") or {}),
        episodes=episodes_path,
        modes=modes,
        seed=int(results["seed"]),
        max_steps=int(results["max_steps"]),
        scenes_dir=scenes_dir,
        max_episodes_per_scene=results.get("max_episodes_per_scene"),
        cache=CacheSettings.from_env(),
        conditions=Conditions.from_record(results.get("conditions")),
    )
    table, meta = read_episodes_table(episodes_path)
    # only the sampled episodes become records (evaluate_scene reads and checks them); of the
    # others only the ids are read, which give each episode its file index and policy seed
    index_of = {str(e): i for i, e in enumerate(table.column("episode_id").to_pylist())}
    seeds = spawn_seeds(request.seed, table.num_rows)
    rows = list(results["episodes"])
    recorded_ids = list(dict.fromkeys(str(r["episode_id"]) for r in rows))
    unknown = [e for e in recorded_ids if e not in index_of]
    if unknown:
        raise VerifyError(f"{path}: episode {unknown[0]!r} is not in {episodes_path}")
    chosen = {recorded_ids[i] for i in sample_indices(len(recorded_ids), sample, sample_seed)}
    recorded = {(str(r["episode_id"]), str(r["mode"])) for r in rows}
    picked = [index_of[e] for e in recorded_ids if e in chosen]
    table_rows = dict(zip(picked, table.take(picked).to_pylist(), strict=True))
    by_scene: dict[str, list] = {}
    for episode_id in recorded_ids:
        if episode_id in chosen:
            i = index_of[episode_id]
            episode_modes = tuple(m for m in modes if (episode_id, m) in recorded)
            by_scene.setdefault(str(table_rows[i]["scene_id"]), []).append(
                (i, table_rows[i], seeds[i], episode_modes)
            )
    recomputed: dict[tuple[str, str | None], dict] = {}
    bar = tqdm(
        total=sum(len(it[3]) for v in by_scene.values() for it in v),
        unit="row",
        desc=f"verifying {path.name}",
        disable=not progress,
    )
    for scene_id, items in by_scene.items():
        key = (str(results.get("episodes_sha256")), scene_id, scenes_dir)
        context = None if contexts is None else contexts.get(key)
        if context is None:
            context = scene_context(request, meta, scene_id)
            if contexts is not None:
                contexts[key] = context
        for _i, mode, row in evaluate_scene(request, meta, scene_id, items, context=context):
            recomputed[(str(row["episode_id"]), mode)] = dict(row)
            bar.update(1)
    bar.close()
    checked = [r for r in rows if r["episode_id"] in chosen]
    fields = [k for k in row_keys(rows[0]) if k not in ("episode_id", "mode")]  # tours: more
    mismatch = first_mismatch(checked, recomputed, fields=fields, with_mode=True)
    return Verification(path, len(checked), len(rows), mismatch, tuple(notes))


# --------------------------------------------------------------------------------------------
# episode files

#: What an episode is given (who, where, the draw); every other column of schema v1 is its ground
#: truth, which verify recomputes from these.
EPISODE_INPUTS = (
    "episode_id",
    "scene_id",
    "split",
    "start_position",
    "start_yaw",
    "target_position",
    "seed",
)
GROUND_TRUTH_FIELDS = tuple(name for name in EPISODE_SCHEMA.names if name not in EPISODE_INPUTS)
#: What a tour episode is given; every other column of schema v3 is its ground truth
#: (``tour_sampling.tour_ground_truth``'s fields), recomputed by verify.
TOUR_EPISODE_INPUTS = (
    "episode_id",
    "scene_id",
    "split",
    "start_position",
    "start_yaw",
    "target_positions",
    "target_kinds",
    "target_normals",
    "seed",
)
TOUR_GROUND_TRUTH_FIELDS = tuple(
    name for name in TOUR_EPISODE_SCHEMA.names if name not in TOUR_EPISODE_INPUTS
)


def verify_episode_file(
    path: str | Path,
    *,
    sample: float = 1.0,
    sample_seed: int = 0,
    scenes_dir: str | None = None,
    progress: bool = False,
) -> Verification:
    """Recompute the ground truth of every episode (or a seeded sample of ``sample``) from its
    start and target, as the generator does, and compare every stored field exactly. A surface
    target's approach point (the navigation path's end, chosen when the target was sampled) is
    taken from the file; everything measured from it is recomputed. A tour file (schema v3):
    each target's G_k and the tour ground truth from the start and targets
    (``TOUR_GROUND_TRUTH_FIELDS``, by the sampler's own ``tour_ground_truth``)."""
    from tqdm import tqdm

    from .cache import CacheSettings
    from .context import SceneContext
    from .episodes import read_episodes
    from .episodes.resolve import load_episode_scene
    from .episodes.sampling import episode_from_ground_truth
    from .groundtruth import episode_ground_truth

    path = Path(path)
    episodes, meta = read_episodes(path)
    chosen = sample_indices(len(episodes), sample, sample_seed)
    by_scene: dict[str, list] = {}
    for i in chosen:
        by_scene.setdefault(episodes[i].scene_id, []).append(episodes[i])
    tours = bool(episodes) and isinstance(episodes[0], TourEpisode)
    recomputed: dict[tuple[str, str | None], dict] = {}
    bar = tqdm(
        total=len(chosen), unit="episode", desc=f"verifying {path.name}", disable=not progress
    )
    for scene_id, scene_episodes in by_scene.items():
        scene = load_episode_scene(meta, scene_id, scenes_dir=scenes_dir, episodes_path=path)
        context = SceneContext.from_scene(scene, meta.spec, cache=CacheSettings.from_env())
        if tours:
            graphs: dict[int, Any] = {}
            for episode in scene_episodes:
                recomputed[(episode.episode_id, None)] = _tour_truth(context, episode, graphs)
                bar.update(1)
            continue
        for episode in scene_episodes:
            truth = episode_ground_truth(context.grid, context.caster, episode, context.spec)
            if truth.inspection is None or truth.navigation is None:
                recomputed[(episode.episode_id, None)] = {"visible_cell_count": 0}
            else:
                again = episode_from_ground_truth(
                    truth,
                    episode_id=episode.episode_id,
                    scene_id=episode.scene_id,
                    split=episode.split,
                    start_xy=episode.start_position[:2],
                    start_yaw=episode.start_yaw,
                    target=episode.target_position,
                    floor_height=float(episode.start_position[2]),
                    seed=episode.seed,
                    target_normal=episode.surface_normal,
                )
                recomputed[(episode.episode_id, None)] = _episode_fields(again)
            bar.update(1)
    bar.close()
    fields = TOUR_GROUND_TRUTH_FIELDS if tours else GROUND_TRUTH_FIELDS
    recorded = [
        {"episode_id": episodes[i].episode_id}
        | {name: getattr(episodes[i], name) for name in fields}
        for i in chosen
    ]
    mismatch = first_mismatch(recorded, recomputed, fields=fields, with_mode=False)
    return Verification(path, len(chosen), len(episodes), mismatch)


def _tour_truth(context: Any, episode: Any, graphs: dict[int, Any]) -> dict:
    """The ground truth of a tour episode recomputed from its start and targets as the sampler
    computes it: each G_k by ``visibility.candidate_set`` (the surface rule for a surface
    target), then ``tour_sampling.tour_ground_truth`` with the centre graph of S's island
    (built once per island of a scene, in ``graphs``). Without a tour (a G_k with no cell in
    S's island) only ``visible_cell_counts`` is recomputed."""
    from .episodes.tour_sampling import tour_ground_truth
    from .seeded_fields import centre_graph
    from .visibility import candidate_set

    grid = context.grid
    start_xy = episode.start_position[:2]
    sets = [
        candidate_set(grid, context.caster, target, context.spec, None, normal)
        for target, normal in zip(
            episode.target_positions, episode.target_surface_normals, strict=True
        )
    ]
    rows, cols = grid.world_to_cell(start_xy)
    label = int(grid.islands[int(rows), int(cols)])
    if label not in graphs:
        graphs[label] = centre_graph(grid, grid.islands == label)
    truth = tour_ground_truth(grid, start_xy, episode.target_positions, sets, graph=graphs[label])
    if truth is None:
        return {"visible_cell_counts": tuple(int(g.sum()) for g in sets)}
    return truth


def _episode_fields(episode: Any) -> dict:
    return {name: getattr(episode, name) for name in GROUND_TRUTH_FIELDS} | {
        "episode_id": episode.episode_id
    }


def is_results_path(path: str | Path) -> bool:
    """Whether ``verify`` reads ``path`` as a results file (JSON) rather than an episode set."""
    return Path(path).suffix.lower() == ".json"
