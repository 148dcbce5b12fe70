"""The evaluation runner: a policy over an episode set in one or more collision modes.

Episodes are sharded by scene across an executor (local processes or Ray,
``sos_bench.executors``). Episode i of the file (in file order) gets the policy seed
``SeedSequence(seed).spawn(n_episodes)[i]`` (first 64-bit word >> 1), the same in every mode, so
results depend on neither the number of workers nor the executor. The driver reads the episode
set (a file or a folder) and hands every shard its scene's episodes. The run is resumable
(``executors.run_resumable``): each finished (mode, episode) row is a part under ``<out>.parts/``
recording the run's key, and a rerun with the same arguments skips them. The results file
(``sos_bench.results``; schema in docs/spec.md) is written last, atomically.

Tour episode sets (schema v3, ``TourEpisode``) run through the same code: each episode has its
own step budget (``max_steps``), its rows add ``results.TOUR_ROW_KEYS`` (``episode_row``) and
their ``spl`` is the tour SPL; they have no SoftSPL (null) and are evaluated under the
geometric visibility rule only (their ground truth is that rule's).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from . import __version__
from .batchsim import reset_many, step_many
from .cache import CacheSettings
from .conditions import DEFAULT_CONDITIONS, Conditions
from .context import SceneContext
from .datasets import portable_episodes_name
from .episodes import Episode, read_episodes_table
from .episodes.io import episodes_from_rows, episodes_sha256
from .episodes.resolve import load_episode_scene
from .episodes.schema import EpisodeSetMetadata
from .episodes.tour_schema import TourEpisode
from .errors import PolicyError, SchemaError
from .executors import Executor, PartsFolder, Shard, resolve_cache, run_resumable
from .freespace import segment_is_free
from .geodesics import distance_field
from .grid import Grid
from .groundtruth import episode_ground_truth
from .io_utils import atomic_write_text
from .metrics import soft_spl, spl
from .modes import Mode
from .policies import LoadedPolicy, PrivilegedInfo, load_policy
from .policy_sandbox import call_with_timeout, plugin_episode, plugin_failure, plugin_grid
from .results import RESULTS_OUTPUT, build_results, results_json, write_trajectories
from .seeds import spawn_seeds
from .sim import MAX_STEPS, EpisodeSim
from .tour_evaluation import OrderedLength, TourOrders, check_tour_conditions, tour_row
from .visibility import VisibilityRule, candidate_set

ALL_MODES = Mode.values()
"""The modes ``--mode all`` evaluates, in results order."""

DEFAULT_STEP_TIMEOUT = 60.0
"""Seconds a policy's reset(), act() or act_batch() may take before the run stops
(``--step-timeout``; 0 or None: no limit)."""


@dataclass(frozen=True)
class EvaluationRequest:
    policy: str
    policy_args: dict[str, Any]
    episodes: Path
    modes: tuple[str, ...]
    seed: int = 0
    trajectories: bool = False
    step_timeout: float | None = DEFAULT_STEP_TIMEOUT
    """Seconds per reset()/act()/act_batch() call; 0 or None: no limit. Not part of the key
    (a row either is computed within it or the run stops)."""
    max_steps: int = MAX_STEPS
    scenes_dir: str | None = None
    max_episodes_per_scene: int | None = None
    """Evaluate only the first N episodes (file order) of each scene (quick runs, the demo)."""
    cache: CacheSettings | None = None
    """The grid cache; not part of the key (it never changes a result). None: from_env()."""
    conditions: Conditions = DEFAULT_CONDITIONS
    """The visibility rule and the noise models (``sos_bench.conditions``)."""

    def __post_init__(self) -> None:
        timeout = self.step_timeout
        if timeout is not None and (
            isinstance(timeout, bool) or not timeout >= 0 or timeout == float("inf")
        ):
            raise ValueError(
                f"step_timeout must be a number of seconds >= 0 (0: no limit), got {timeout!r}"
            )

    def key(self, episodes_sha256: str, policy_sha256: str | None = None) -> str:
        data = {
            "policy": self.policy,
            "args": self.policy_args,
            "episodes": episodes_sha256,
            "policy_sha256": policy_sha256,
            "seed": self.seed,
            "max_steps": self.max_steps,
            "version": __version__,
            "limit": self.max_episodes_per_scene,
            "trajectories": self.trajectories,
        }
        if not self.conditions.is_default:  # default runs keep the key they always had
            data["conditions"] = self.conditions.to_dict()
        return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


GoalDistances = Callable[[Sequence[npt.ArrayLike]], list[float]]
"""SoftSPL's distance to G (m) at each of the given world points (x, y)."""


def noise_seed(policy_seed: int) -> int:
    """The seed of an episode's noise generators: the first child of its policy seed's
    SeedSequence (the same in every mode; never the stream the policy is seeded with)."""
    (child,) = np.random.SeedSequence(policy_seed).spawn(1)
    return int(child.generate_state(1, np.uint64)[0] >> np.uint64(1))


def episode_by_rule(
    context: SceneContext, episode: Episode, rule: VisibilityRule
) -> tuple[Episode, np.ndarray]:
    """(the episode with its inspection ground truth recomputed by ``rule``, its candidate set
    G), docs/spec.md section 6. The geometric rule is the episode file's own: returned as it
    is. When G is empty or unreachable by the rule, the episode keeps its file's inspection
    path (no policy can succeed: its rows score 0) and G is that of the geometric rule."""
    normal = episode.surface_normal
    if rule.geometric:
        return episode, candidate_set(
            context.grid, context.caster, episode.target_position, context.spec, normal=normal
        )
    truth = episode_ground_truth(context.grid, context.caster, episode, context.spec, rule=rule)
    if truth.inspection is None:
        return episode, candidate_set(
            context.grid, context.caster, episode.target_position, context.spec, normal=normal
        )
    floor = float(episode.start_position[2])
    goal = truth.inspection.goal_xy
    changed = dataclasses.replace(
        episode,
        inspection_goal=np.array([goal[0], goal[1], floor]),
        inspection_path=truth.inspection.points,
        inspection_path_length=truth.inspection.length,
        navigation_visible_length=truth.navigation_visible_length,
        visible_cell_count=int(truth.goal_set.sum()),
    )
    return changed, truth.goal_set


@dataclass(frozen=True)
class EpisodeJob:
    """One (episode, mode) of a scene shard: its file index in the episode set and policy seed."""

    index: int
    episode: Episode | TourEpisode
    mode: str
    seed: int


class GoalFields:
    """SoftSPL's distances of each episode (to its candidate set G, at the start and at the
    end) from a distance field computed when its first job asks and dropped after its last
    job: a scene's fields never all sit in memory. The field is first marched only as far as
    the start (``band``); a job that needs a point beyond it gets the full field, so every
    distance is the full field's, bit for bit."""

    def __init__(
        self,
        context: SceneContext,
        jobs: Iterable[EpisodeJob],
        goal_sets: dict[int, np.ndarray] | None = None,
    ) -> None:
        """goal_sets: G by file index where already computed (the non-geometric rules)."""
        self.context = context
        self._goal_sets = goal_sets or {}
        self._left: dict[int, int] = {}
        for job in jobs:
            self._left[job.index] = self._left.get(job.index, 0) + 1
        self._fields: dict[int, tuple[np.ndarray, float]] = {}

    @staticmethod
    def band(episode: Episode) -> float:
        """How far (m) the first march goes: past the start's distance to G, which the
        inspection path's length bounds up to the FMM's error (at most 4 % and 0.13 m more
        on the sos-procedural-v1 test split)."""
        return 1.1 * float(episode.inspection_path_length) + 0.5

    def _field(self, job: EpisodeJob, limit: float | None) -> np.ndarray:
        ctx, episode = self.context, job.episode
        assert isinstance(episode, Episode)  # a tour has no SoftSPL (evaluate_scene)
        G = self._goal_sets.get(job.index)
        if G is None:
            G = candidate_set(
                ctx.grid,
                ctx.caster,
                episode.target_position,
                ctx.spec,
                normal=episode.surface_normal,
            )
            self._goal_sets[job.index] = G
        return distance_field(ctx.grid, G, limit=limit)

    def distances(self, job: EpisodeJob, points: Sequence[npt.ArrayLike]) -> list[float]:
        """The field's distance (m) at each world point (x, y), as ``field_at`` reads it; each
        job asks once."""
        grid = self.context.grid
        entry = self._fields.get(job.index)
        if entry is None:
            assert isinstance(job.episode, Episode)
            limit = self.band(job.episode)
            entry = (self._field(job, limit), limit)
        field, limit = entry
        if np.isfinite(limit) and not all(np.isfinite(field[cell_of(grid, p)]) for p in points):
            entry = (self._field(job, None), np.inf)
            field = entry[0]
        self._left[job.index] -= 1
        if self._left[job.index]:
            self._fields[job.index] = entry
        else:
            self._fields.pop(job.index, None)
            self._goal_sets.pop(job.index, None)
        return [field_at(grid, field, p) for p in points]


RowCallback = Callable[[int, str, dict], None]
"""Called with (file index, mode, results row) of each row as it is done."""


@dataclass(frozen=True)
class _Running:
    """An episode under way in ``run_episodes``: its slot, job, simulator, latest observation
    and the policy's copy of its Episode (privileged policies)."""

    slot: int
    job: EpisodeJob
    sim: EpisodeSim
    obs: dict
    their_episode: Episode | TourEpisode | None


def run_episodes(
    context: SceneContext,
    loaded: LoadedPolicy,
    jobs: Iterable[EpisodeJob],
    goal_distances: Callable[[EpisodeJob], GoalDistances | None],
    *,
    step_timeout: float | None = None,
    max_steps: int = MAX_STEPS,
    keep_trajectory: bool = False,
    on_row: RowCallback | None = None,
    conditions: Conditions = DEFAULT_CONDITIONS,
    privileged_grid: Grid | None = None,
    ordered_lengths: Callable[[EpisodeJob], OrderedLength | None] | None = None,
) -> list[tuple[int, str, dict]]:
    """The episode loop: the jobs of one scene in lockstep, at most ``loaded.batch_size`` at
    once (one for a policy without ``act_batch``: a single episode is a batch of one), every
    step of all of them in one batched simulator call (sos_bench.batchsim renders and tests
    visibility in one call each). A policy with ``act_batch`` (batch_size > 1) starts episode
    k in a free slot s with ``reset(seed=..., slot=s)`` and acts for all with one
    ``act_batch`` call per step; any other with ``reset(seed=...)`` and ``act(obs)``. A
    finished episode frees its slot for the next job (job order); a policy whose actions for
    an episode do not depend on the other episodes of the batch gets the same rows at any
    batch size. ``goal_distances(job)``: SoftSPL's distances of the job's episode (None: no
    SoftSPL); ``privileged_grid``: the ``plugin_grid`` a privileged policy sees (default: a
    new copy); ``conditions``: the visibility rule and noise (the episodes' ground truth must
    be that of the rule, ``episode_by_rule``; the noise is seeded by ``noise_seed(job.seed)``);
    ``ordered_lengths(job)``: the order regret's reference of a tour job (default: a
    ``TourOrders`` of the context). Returns ``(index, mode, row)`` per job; ``on_row`` gets each
    as it is done."""
    policy = loaded.policy
    batched = loaded.batch_size > 1
    queue = deque(jobs)
    free_slots = list(range(loaded.batch_size))[::-1]
    running: list[_Running] = []
    if loaded.privileged and privileged_grid is None:
        privileged_grid = plugin_grid(context)
    done: list[tuple[int, str, dict]] = []
    if ordered_lengths is None:
        orders = TourOrders(context)
        ordered_lengths = lambda job: orders.of(job.episode)  # noqa: E731

    def finish(slot: int, job: EpisodeJob, sim: EpisodeSim) -> None:
        row = episode_row(sim, goal_distances(job), keep_trajectory, ordered_lengths(job))
        if on_row is not None:
            on_row(job.index, job.mode, row)
        done.append((job.index, job.mode, row))
        free_slots.append(slot)

    while queue or running:
        starting: list[tuple[int, EpisodeJob, EpisodeSim]] = []
        while queue and free_slots:
            job, slot = queue.popleft(), free_slots.pop()
            sim = EpisodeSim(
                context,
                job.episode,
                job.mode,
                depth_resolution=loaded.depth_resolution,
                max_steps=max_steps,
                policy_name=loaded.id,
                conditions=conditions,
                noise_seed=noise_seed(job.seed),
                render_depth=loaded.reads_depth,
            )
            where = f"policy {loaded.id!r}, episode {job.episode.episode_id!r}"
            slot_argument = {"slot": slot} if batched else {}
            try:
                call_with_timeout(step_timeout, policy.reset, seed=job.seed, **slot_argument)
            except (Exception, SystemExit) as err:
                raise plugin_failure(where, "reset()", err, step_timeout) from None
            starting.append((slot, job, sim))
        for (slot, job, sim), obs in zip(
            starting, reset_many([s for _, _, s in starting]), strict=True
        ):
            if sim.done:
                finish(slot, job, sim)
            else:
                their_episode = (
                    plugin_episode(job.episode)  # type: ignore[arg-type]  # tours: a copy too
                    if loaded.privileged
                    else None
                )
                running.append(_Running(slot, job, sim, obs, their_episode))
        if not running:
            continue
        for run in running:
            if loaded.privileged:
                run.obs["privileged"] = PrivilegedInfo(
                    pose=run.sim.pose, episode=run.their_episode, grid=privileged_grid
                )
        actions = _actions(loaded, running, step_timeout)
        results = step_many([run.sim for run in running], actions, observe_done=False)
        still = []
        for run, (next_obs, finished, _) in zip(running, results, strict=True):
            if finished or next_obs is None:
                finish(run.slot, run.job, run.sim)
            else:
                still.append(dataclasses.replace(run, obs=next_obs))
        running = still
    return done


def _actions(
    loaded: LoadedPolicy, running: Sequence[_Running], step_timeout: float | None
) -> Sequence[Any]:
    """The policy's actions for the running episodes: one ``act_batch`` call, or ``act`` for
    the one episode of a policy without it."""
    policy = loaded.policy
    if loaded.batch_size == 1:
        (run,) = running
        where = (
            f"policy {loaded.id!r}, episode {run.job.episode.episode_id!r}, step {run.sim.steps}"
        )
        try:
            return [call_with_timeout(step_timeout, policy.act, run.obs)]
        except (Exception, SystemExit) as err:
            raise plugin_failure(where, "act()", err, step_timeout) from None
    where = (
        f"policy {loaded.id!r}, episodes "
        f"{', '.join(repr(run.job.episode.episode_id) for run in running[:3])}"
        f"{' ...' if len(running) > 3 else ''}"
    )
    observations = [run.obs for run in running]
    slots = [run.slot for run in running]
    try:
        actions = call_with_timeout(step_timeout, policy.act_batch, observations, slots)
    except (Exception, SystemExit) as err:
        raise plugin_failure(where, "act_batch()", err, step_timeout) from None
    if len(actions) != len(running):
        raise PolicyError(
            f"{where}: act_batch() returned {len(actions)} actions for {len(running)} observations"
        )
    return actions


def run_episode(
    context: SceneContext,
    loaded: LoadedPolicy,
    episode: Episode | TourEpisode,
    mode: str,
    seed: int,
    *,
    goal_distances: GoalDistances | None = None,
    step_timeout: float | None = None,
    max_steps: int = MAX_STEPS,
    keep_trajectory: bool = False,
    privileged_grid: Grid | None = None,
    conditions: Conditions = DEFAULT_CONDITIONS,
    ordered_length: OrderedLength | None = None,
) -> dict:
    """One episode of one policy in one mode (``run_episodes`` with a batch of one); returns
    its results row (and trajectory). ordered_length: a tour's order regret reference
    (default: computed on the context's grid)."""
    ((_, _, row),) = run_episodes(
        context,
        loaded,
        [EpisodeJob(0, episode, mode, seed)],
        lambda job: goal_distances,
        step_timeout=step_timeout,
        max_steps=max_steps,
        keep_trajectory=keep_trajectory,
        conditions=conditions,
        privileged_grid=privileged_grid,
        ordered_lengths=None if ordered_length is None else lambda job: ordered_length,
    )
    return row


def episode_row(
    sim: EpisodeSim,
    goal_distances: GoalDistances | None,
    keep_trajectory: bool,
    ordered_length: OrderedLength | None = None,
) -> dict:
    """The results row of a finished episode (its trajectory too, if asked).

    Of a tour episode (``tour_row``): ``ROW_KEYS`` with ``success`` = every target seen, ``spl``
    = the tour SPL ``s * tour_length / max(p, tour_length)``, ``soft_spl`` null, then
    ``results.TOUR_ROW_KEYS``; ``ordered_length``: the order regret's reference (default: a
    ``TourOrders`` of the simulator's context)."""
    if sim.outcome is None:
        raise ValueError(f"episode {sim.episode.episode_id!r} is not finished")
    if isinstance(sim.episode, TourEpisode):
        return tour_row(sim, sim.episode, keep_trajectory, ordered_length)
    episode = sim.episode
    inspection_length = float(episode.inspection_path_length)
    p = float(sim.path_length)
    row = {
        "episode_id": episode.episode_id,
        "scene_id": episode.scene_id,
        "mode": sim.mode.value,
        "success": bool(sim.success),
        "spl": float(spl(np.array([sim.success]), np.array([inspection_length]), np.array([p]))[0]),
        "soft_spl": None,
        "path_length": p,
        "steps": int(sim.steps),
        "collisions": int(sim.collisions),
        "outcome": sim.outcome.value,
    }
    if goal_distances is not None:
        if sim.success:
            (d0,), d1 = goal_distances([episode.start_position[:2]]), 0.0
        else:
            d0, d1 = goal_distances([episode.start_position[:2], sim.pose[:2]])
        row["soft_spl"] = float(soft_spl(np.array([d1]), np.array([d0]), np.array([p]))[0])
    if keep_trajectory:
        row["trajectory"] = np.asarray(sim.trajectory, dtype=float).tolist()
    return row


def cell_of(grid: Grid, xy: npt.ArrayLike) -> tuple[int, int]:
    """The (row, column) of the grid cell holding the world point (x, y)."""
    (r,), (c,) = grid.world_to_cell(np.asarray(xy, float).reshape(1, 2))
    return int(r), int(c)


def field_at(grid: Grid, field: np.ndarray, xy: npt.ArrayLike) -> float:
    """A distance field's value at the world point (x, y): its cell's, or, where that is inf
    (not free), the nearest finite cell's plus the straight distance to it."""
    value = float(field[cell_of(grid, xy)])
    if np.isfinite(value):
        return value
    finite = np.isfinite(field)
    rows, cols = np.nonzero(finite)
    centres = grid.cell_centers(rows, cols)
    k = int(np.argmin(np.hypot(*(centres - np.asarray(xy, float)).T)))
    return float(field[rows[k], cols[k]] + np.hypot(*(centres[k] - np.asarray(xy, float))))


def _part_name(mode: str, index: int) -> str:
    return f"{mode}-{index:06d}.json"


def check_episodes_on_grid(
    episodes: Iterable[Episode | TourEpisode], grid: Grid, where: str | Path
) -> None:
    """SchemaError (naming ``where``, the episode and the field) for an episode whose start is
    not on the navigable grid or whose target (a tour's: any of its targets) lies outside the
    grid."""
    height, width = grid.shape
    for episode in episodes:
        start = np.asarray(episode.start_position[:2], dtype=np.float64)
        if not segment_is_free(grid, start, start):
            raise SchemaError(
                f"{where}: episode_id {episode.episode_id!r}: start_position "
                f"({start[0]:.3f}, {start[1]:.3f}) is not on the navigable grid "
                f"of scene {episode.scene_id!r}"
            )
        if isinstance(episode, TourEpisode):
            targets = [
                (f"target_positions[{k}]", t) for k, t in enumerate(episode.target_positions)
            ]
        else:
            targets = [("target_position", episode.target_position)]
        for field, target in targets:
            (row,), (col,) = grid.world_to_cell(np.asarray(target[:2])[None])
            if not (0 <= row < height and 0 <= col < width):
                x, y = target[:2]
                raise SchemaError(
                    f"{where}: episode_id {episode.episode_id!r}: {field} "
                    f"({x:.3f}, {y:.3f}) lies outside the grid of scene "
                    f"{episode.scene_id!r}"
                )


SceneItem = tuple[int, dict, int, tuple[str, ...]]
"""(file index, episode row, policy seed, modes) of an episode with rows to compute."""


def scene_context(
    request: EvaluationRequest, meta: EpisodeSetMetadata, scene_id: str
) -> SceneContext:
    """The context a request's episodes of ``scene_id`` run in: the scene as the episode set
    names it (``request.scenes_dir``), its grid through the request's cache."""
    scene = load_episode_scene(
        meta, scene_id, scenes_dir=request.scenes_dir, episodes_path=request.episodes
    )
    cache = request.cache if request.cache is not None else CacheSettings.from_env()
    return SceneContext.from_scene(scene, meta.spec, cache=cache)


def evaluate_scene(
    request: EvaluationRequest,
    meta: EpisodeSetMetadata,
    scene_id: str,
    items: Sequence[SceneItem],
    on_row: RowCallback | None = None,
    context: SceneContext | None = None,
) -> list[tuple[int, str, dict]]:
    """Evaluate one scene's episodes. items: ``(file index, episode row, policy seed, modes)``
    for every episode with rows to compute (episode rows as ``Episode.to_row`` / the table give
    them). Returns ``(index, mode, results row)`` for each; ``on_row`` gets each as it is done.
    context: the scene's ``scene_context`` where the caller has it (``verify`` shares one
    between the results files of a table); None: built here."""
    if not items:
        return []
    if context is None:
        context = scene_context(request, meta, scene_id)
    loaded = load_policy(request.policy, request.policy_args)
    records = episodes_from_rows([row for _i, row, _seed, _modes in items], request.episodes)
    episodes = {item[0]: record for item, record in zip(items, records, strict=True)}
    check_episodes_on_grid(episodes.values(), context.grid, request.episodes)
    conditions = request.conditions
    check_tour_conditions(episodes.values(), conditions, request.episodes)
    goal_sets: dict[int, np.ndarray] = {}
    if not conditions.rule.geometric:
        for i, episode in episodes.items():
            assert isinstance(episode, Episode)  # check_tour_conditions: no tours here
            episodes[i], goal_sets[i] = episode_by_rule(context, episode, conditions.rule)
    jobs = [
        EpisodeJob(i, episodes[i], mode, seed) for i, row, seed, modes in items for mode in modes
    ]
    fields = GoalFields(context, [j for j in jobs if isinstance(j.episode, Episode)], goal_sets)
    orders = TourOrders(context)

    def distances(job: EpisodeJob) -> GoalDistances | None:
        if isinstance(job.episode, TourEpisode):
            return None  # a tour has no SoftSPL
        return functools.partial(fields.distances, job)

    options: dict[str, Any] = {
        "step_timeout": request.step_timeout,
        "max_steps": request.max_steps,
        "keep_trajectory": request.trajectories,
        "conditions": conditions,
    }
    if loaded.batch_size > 1:
        return run_episodes(
            context,
            loaded,
            jobs,
            distances,
            on_row=on_row,
            ordered_lengths=lambda job: orders.of(job.episode),
            **options,
        )
    done = []
    privileged_grid = plugin_grid(context) if loaded.privileged else None
    for job in jobs:  # one batch of one after another
        result = run_episode(
            context,
            loaded,
            job.episode,
            job.mode,
            job.seed,
            goal_distances=distances(job),
            privileged_grid=privileged_grid,
            ordered_length=orders.of(job.episode),
            **options,
        )
        if on_row is not None:
            on_row(job.index, job.mode, result)
        done.append((job.index, job.mode, result))
    return done


def _scene_parts(
    request: EvaluationRequest,
    meta: EpisodeSetMetadata,
    scene_id: str,
    items: Sequence[SceneItem],
    run_key: str,
    emit: Callable[[str, bytes], None],
) -> None:
    """One shard of a run: a scene's items; each (mode, episode) row is a part that records the
    run's key."""

    def on_row(i: int, mode: str, row: dict) -> None:
        emit(_part_name(mode, i), json.dumps({"run_key": run_key, "row": row}).encode("utf-8"))

    evaluate_scene(request, meta, scene_id, items, on_row=on_row)


def evaluate(
    request: EvaluationRequest,
    out: Path,
    *,
    workers: int | None = None,
    executor: Executor | None = None,
    progress: bool = True,
    restart: bool = False,
) -> dict:
    """Run the request and write the results JSON to ``out``; returns the results dict.

    executor: a ``sos_bench.executors`` executor (default: ``LocalExecutor(workers)``).
    restart: discard the finished rows under ``<out>.parts/`` (of this run or another).
    """
    out = Path(out)
    request = dataclasses.replace(request, cache=resolve_cache(request.cache))
    table, meta = read_episodes_table(request.episodes)
    table_rows = table.to_pylist()
    episodes = episodes_from_rows(table_rows, request.episodes)
    check_tour_conditions(episodes, request.conditions, request.episodes)
    sha = episodes_sha256(request.episodes)
    loaded = load_policy(request.policy, request.policy_args)  # fail early, in this process
    seeds = spawn_seeds(request.seed, len(episodes))
    key = request.key(sha, loaded.sha256)

    by_scene: dict[str, list[int]] = {}
    for i, ep in enumerate(episodes):
        by_scene.setdefault(ep.scene_id, []).append(i)
    if request.max_episodes_per_scene:
        by_scene = {s: idx[: request.max_episodes_per_scene] for s, idx in by_scene.items()}
    selected = sorted(i for idx in by_scene.values() for i in idx)

    def plan(folder: PartsFolder) -> list[Shard]:
        shards = []
        for scene_id, idx in by_scene.items():
            items: list[SceneItem] = []
            for i in idx:
                modes = tuple(
                    m for m in request.modes if not folder.part(_part_name(m, i)).exists()
                )
                if modes:
                    items.append((i, table_rows[i], seeds[i], modes))
            if items:
                shards.append(
                    Shard(
                        (request, meta, scene_id, items, key),
                        parts=sum(len(modes) for *_, modes in items),
                    )
                )
        return shards

    def merge(folder: PartsFolder) -> dict:
        rows, trajectories = [], []
        for mode in request.modes:
            for i in selected:
                name = _part_name(mode, i)
                part = json.loads(folder.part(name).read_text(encoding="utf-8"))
                if part.get("run_key") != key:
                    raise folder.foreign_part(name)
                row = part["row"]
                traj = row.pop("trajectory", None)
                if traj is not None:
                    trajectories.append((row["episode_id"], mode, traj))
                rows.append(row)
        trajectories_file = write_trajectories(out, trajectories).name if trajectories else None
        results = build_results(
            episodes_file=portable_episodes_name(request.episodes),
            episodes_sha256=sha,
            episodes_requested=len(episodes),
            meta=meta,
            policy=loaded.describe(),
            privileged=loaded.privileged,
            seed=request.seed,
            max_steps=request.max_steps,
            max_episodes_per_scene=request.max_episodes_per_scene,
            modes=request.modes,
            rows=rows,
            trajectories_file=trajectories_file,
            conditions=request.conditions.record(),
        )
        atomic_write_text(out, results_json(results))
        return results

    return run_resumable(
        out,
        key,
        plan,
        _scene_parts,
        merge,
        total=len(selected) * len(request.modes),
        executor=executor,
        workers=workers,
        progress=progress,
        description=f"evaluating {request.policy}",
        unit="episode",
        replaces=RESULTS_OUTPUT,
        restart=restart,
    )
