"""Gymnasium environments over sos-bench episodes, reusing the harness simulator (sos_bench.sim).

    import gymnasium as gym
    import sos_bench.learn.envs  # registers the ids
    env = gym.make("sos/Inspection-v1", episodes="train-30.parquet")   # or an episode folder
    env = gym.make("sos/Inspection-v1", dataset="sos-procedural-v1")    # split="train"
    # in subprocesses (SubprocVecEnv), name the module so that gym.make imports it:
    env = gym.make("sos_bench.learn.envs:sos/Inspection-v1", episodes=...)

An environment needs an episode source, and there is no default one (never the test split):
an episode file or folder (``episodes=``, the fast way: ground truth precomputed by
``sos-bench generate``), or a dataset split's scenes (``dataset="sos-procedural-v1"``,
``split="train"`` by default) from which episodes are drawn on the fly: each reset samples a
new episode with the generator's rules (sos_bench.episodes.sampling), seeded from the env's
``np_random``, which costs the ground truth of one episode (about 0.2 s) per reset.

Ids: ``sos/Inspection-v1`` (the paper's reward, sos_bench.learn.rewards; episodes end when the
target becomes visible, on a collision, or after max_steps), ``sos/PointNav-v1`` (habitat-style
point-goal reward; episodes end within 0.2 m of the target, on a collision or after max_steps)
and ``sos/InspectionTour-v1`` (task ``tour``: tour episodes of several targets, episode schema
v3, from a file or drawn on the fly from a tour split such as ``dataset="sos-tour-v1"``;
the inspection reward summed over the unseen targets with a bonus per target seen,
``rewards.tour_reward_terms``; episodes end when every target has been seen, on a collision or
after the episode's own step budget, ``TourEpisode.max_steps``).
Collisions end an episode with -10, as in the paper's training (mode ``ncns``); pass
``mode="cs"`` or ``"cns"`` to train with collisions allowed. ``ceilings=CeilingRandomisation()``
(sos_bench.learn.ceilings) shows each episode's scene in a ceiling variant drawn at reset (none,
another height, holes), so that a policy cannot depend on the ceiling; None (the default): the
scenes as they are. ``visibility``, ``depth_noise`` and ``actuation_noise`` take the names of
``sos-bench evaluate``'s options (sos_bench.conditions), to train under the rule and the noise
a policy is evaluated with; each episode's noise is seeded from the env's ``np_random`` (drawn
only when there is noise). The rewards read the true pose, and the inspection reward's G_opt
is the episode file's (geometric) one.

The observation is a Dict with exactly what the harness gives a plugin, produced by the same
``sim.make_observation``: ``depth`` float32 [H, W], ``target_vector`` [2], ``target_angle`` [1],
``prev_actions`` [3, 3], ``step`` [1] (scalars as 1-element arrays). The action is a Box of 3
with the simulator's semantics (u1 <= 0.5 forward by u2 * 0.35 m, else turn by u3 * pi/4).
The tour task's observation also holds the tour slots (``observation.TOUR_FIELDS``:
``targets_vector`` [K_max, 2], ``targets_angle``, ``targets_normal``, ``targets_seen``,
``targets_mask``), and its single-target keys hold the unseen target nearest in straight-line
distance (the simulator's rule), so that a single-target network trains on tours unchanged.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..cache import CacheSettings
from ..conditions import Conditions
from ..context import SceneContext
from ..errors import DatasetError
from ..memory import MEMORY_CHANNELS, MEMORY_KEY, EgocentricMemory
from ..observation import TOUR_FIELDS, array_form, gym_fields, harness_form
from ..sim import MAX_STEPS, EpisodeSim
from . import rewards
from .ceilings import CeilingRandomisation, ceiling_variant_contexts
from .registration import TASKS, register_envs

if TYPE_CHECKING:  # the episode modules import pyarrow, which envs loads only when needed
    from ..episodes.sampling import EpisodeSampler, SamplingParameters
    from ..episodes.schema import Episode, EpisodeSetMetadata
    from ..episodes.tour_sampling import TourSampler, TourSamplingParameters
    from ..episodes.tour_schema import TourEpisode

_FIELD_CACHE = 256
_CONTEXTS: dict = {}
"""Scene contexts shared by every env of a process (a DummyVecEnv holds many envs): (scene
sha256, spec) -> SceneContext, so that each scene's grid and Embree scene are built once."""


class LiveEpisodes:
    """Episodes drawn on reset from the scenes of a dataset split (EpisodeSampler, ground truth
    included; with ``tour``, tour episodes by the TourSampler, K drawn from ``targets``, by
    default the split's). Scenes are loaded on first use and shared by every env of the
    process."""

    def __init__(
        self,
        dataset: str,
        split: str = "train",
        *,
        scenes_dir: str | None = None,
        params: SamplingParameters | TourSamplingParameters | None = None,
        tour: bool = False,
        targets: Sequence[int] | None = None,
    ) -> None:
        from ..datasets import load_recipe
        from ..episodes.sampling import SamplingParameters
        from ..episodes.tour_sampling import TourSamplingParameters
        from ..spec import DEFAULT_SPEC

        self.split = load_recipe(dataset).split(split, scenes_dir=scenes_dir)
        self.spec = DEFAULT_SPEC
        self.tour = bool(tour)
        counts = tuple(int(k) for k in targets) if targets else self.split.targets
        where = f"dataset {dataset!r} split {split!r}"
        self.params: SamplingParameters | TourSamplingParameters
        if params is not None:
            self.params = params
        elif self.tour:
            if not counts:
                raise DatasetError(
                    f"{where} holds single-target episodes; the tour task draws tours from a "
                    "split with targets (e.g. sos-tour-v1) or with targets=(K, ...) given"
                )
            self.params = TourSamplingParameters(targets=counts, target_kind=self.split.target_kind)
        elif counts:
            raise DatasetError(f"{where} holds tour episodes: draw them with the tour task")
        else:
            self.params = SamplingParameters(target_kind=self.split.target_kind)

    @property
    def max_steps(self) -> int:
        """The longest step budget a drawn tour can have (its tour as long as the rules allow,
        ``tour_sampling.tour_step_budget``); MAX_STEPS for single-target episodes."""
        from ..episodes.tour_sampling import TourSamplingParameters, tour_step_budget

        p = self.params
        if not isinstance(p, TourSamplingParameters):
            return MAX_STEPS
        k = max(p.targets)
        return tour_step_budget(k * p.max_tour_length_per_target, k)

    def _sampler(self, scene_arg: str) -> tuple[EpisodeSampler | TourSampler, SceneContext]:
        from ..episodes.sampling import EpisodeSampler
        from ..episodes.tour_sampling import TourSampler, TourSamplingParameters

        key = ("live", scene_arg, self.spec, self.params)
        if key not in _CONTEXTS:
            context = SceneContext.load(scene_arg, self.spec, cache=CacheSettings.from_env())
            p = self.params
            sampler = (
                TourSampler(context.scene, context.grid, p, self.spec, caster=context.caster)
                if isinstance(p, TourSamplingParameters)
                else EpisodeSampler(
                    context.scene, context.grid, p, self.spec, caster=context.caster
                )
            )
            _CONTEXTS[key] = (sampler, context)
        return _CONTEXTS[key]

    def draw(self, rng: np.random.Generator) -> tuple[Episode | TourEpisode, SceneContext]:
        """(episode, SceneContext): a scene of the split, then an episode in it (of a tour:
        then K, uniform over the targets list), all from rng."""
        from ..episodes.sampling import EpisodeSampler

        scene_arg = self.split.scenes[int(rng.integers(len(self.split.scenes)))]
        sampler, context = self._sampler(scene_arg)
        seed = int(rng.integers(2**63))
        name = f"{sampler.scene.scene_id}:live-{seed:016x}"
        if isinstance(sampler, EpisodeSampler):
            return sampler.sample(name, self.split.name, seed), context
        counts = sampler.params.targets
        k = counts[int(rng.integers(len(counts)))]
        return sampler.sample(name, self.split.name, seed, k), context


def observation_space(
    depth_resolution: tuple[int, int],
    max_depth: float,
    max_steps: int,
    target_normal: bool = False,
    memory_cells: int = 0,
    memory_channels: int = MEMORY_CHANNELS,
    tour: bool = False,
) -> spaces.Dict:
    """The Dict space of the observation contract (sos_bench.observation), scalars as (1,);
    with ``target_normal`` also the surface target's normal (off by default: the shipped
    networks were trained on the space without it); with ``memory_cells`` N > 0 also
    ``memory``, float32 [C, N, N] in [0, 1], C = ``memory_channels`` (sos_bench.memory: what
    the policy remembers, computed from the observations); with ``tour`` also the tour slots
    (``observation.TOUR_FIELDS``)."""
    boxes: dict[str, spaces.Space] = {}
    for field in (*gym_fields(target_normal), *(TOUR_FIELDS if tour else ())):
        low, high = field.bounds(depth_resolution, max_depth, max_steps)
        boxes[field.key] = spaces.Box(low, high, low.shape, np.dtype(field.dtype))
    if memory_cells:
        shape = (int(memory_channels), int(memory_cells), int(memory_cells))
        boxes[MEMORY_KEY] = spaces.Box(0.0, 1.0, shape, np.float32)
    return spaces.Dict(boxes)


def to_env_observation(obs: dict, target_normal: bool = False, tour: bool = False) -> dict:
    """The harness observation with its scalars as 1-element arrays (the Dict space's form);
    ``tour``: with the tour slots (arrays already)."""
    out = array_form(obs, target_normal)
    if tour:
        out.update((f.key, obs[f.key]) for f in TOUR_FIELDS)
    return out


class SosEnv(gym.Env):
    # gymnasium declares metadata an instance attribute, so a ClassVar would not type-check
    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        episodes: str
        | Path
        | tuple[Sequence[Episode | TourEpisode], EpisodeSetMetadata]
        | None = None,
        *,
        dataset: str | None = None,
        split: str = "train",
        task: str = "inspection",
        mode: str = "ncns",
        depth_resolution: tuple[int, int] = (64, 64),
        max_steps: int = MAX_STEPS,
        scenes_dir: str | None = None,
        ceilings: CeilingRandomisation | None = None,
        visibility: str = "geometric",
        depth_noise: str = "none",
        actuation_noise: str = "none",
        target_normal: bool = False,
        memory_cells: int = 0,
        memory_channels: int = MEMORY_CHANNELS,
        collision_penalty: float = 0.0,
        targets: Sequence[int] | None = None,
    ) -> None:
        """target_normal: add the observation's ``target_normal`` (docs/spec.md section 16) to
        the space; off by default, so the space is the one the shipped networks expect.
        memory_cells: N > 0 adds ``memory`` [C, N, N], the egocentric map that
        sos_bench.memory.EgocentricMemory builds from the observations (0: none);
        memory_channels: C (3: obstacles, visits, bumps; 2: the first layout, without bumps).
        collision_penalty: subtracted from the reward of every non-terminal step the simulator
        cut short (sos_bench.learn.rewards; 0: the rewards of the paper and of habitat).
        task: ``inspection`` and ``pointnav`` take single-target episodes, ``tour`` tour
        episodes (schema v3); max_steps is the budget of a single-target episode, a tour's is
        its own (``TourEpisode.max_steps``). targets: the tour task drawing episodes on the fly
        (``dataset=``) gives each K drawn from this list (default: the split's ``targets``)."""
        from ..episodes import read_episodes

        if task not in TASKS:
            raise ValueError(f"task must be one of {TASKS}, got {task!r}")
        self._live: LiveEpisodes | None = None
        self._episodes_path: Path | None = None
        self._episodes: list[Episode | TourEpisode]
        self._meta: EpisodeSetMetadata | None
        if dataset is not None:
            if episodes is not None:
                raise ValueError(
                    "give episodes (a file) or dataset (on-the-fly sampling), not both"
                )
            self._live = LiveEpisodes(
                dataset, split, scenes_dir=scenes_dir, tour=task == "tour", targets=targets
            )
            self._episodes, self._meta = [], None
            spec = self._live.spec
        else:
            if episodes is None:
                raise DatasetError(
                    "an environment needs an episode source: episodes=FILE or "
                    "FOLDER, or dataset=NAME (episodes drawn on the fly from its "
                    "split, 'train' by default)"
                )
            if isinstance(episodes, (str, Path)):
                self._episodes, self._meta = read_episodes(episodes)
                self._episodes_path = Path(episodes)
            else:
                self._episodes, self._meta = list(episodes[0]), episodes[1]
            if not self._episodes:
                raise ValueError("no episodes")
            _check_episode_kind(task, self._episodes, episodes)
            spec = self._meta.spec
        self.task, self.mode, self.max_steps = task, mode, int(max_steps)
        self.tour = task == "tour"
        if self.tour:
            # the space's bound of ``step``: the longest budget of the file, or of the tours
            # the rules can draw (each episode ends at its own)
            self.max_steps = (
                self._live.max_steps
                if self._live is not None
                else max(int(getattr(e, "max_steps", 0)) for e in self._episodes)
            )
        self.collision_penalty = rewards.checked_collision_penalty(collision_penalty)
        if len(depth_resolution) != 2:
            raise ValueError(f"depth_resolution must be (height, width), got {depth_resolution!r}")
        self.depth_resolution = (int(depth_resolution[0]), int(depth_resolution[1]))
        self.scenes_dir = scenes_dir
        self.ceilings = ceilings
        self.conditions = Conditions(visibility, depth_noise, actuation_noise)
        self.target_normal = bool(target_normal)
        self.memory = None
        if memory_cells:
            self.memory = EgocentricMemory(int(memory_cells), spec, int(memory_channels))
        self.observation_space = observation_space(
            self.depth_resolution,
            spec.max_depth,
            self.max_steps,
            self.target_normal,
            int(memory_cells),
            int(memory_channels),
            self.tour,
        )
        self.action_space = spaces.Box(
            np.array([0.0, 0.0, -1.0], np.float32), np.ones(3, np.float32), (3,), np.float32
        )
        self._contexts: dict = {}
        self._fields: OrderedDict = OrderedDict()
        self.sim: EpisodeSim | None = None
        self.episode: Episode | TourEpisode | None = None

    # -- scenes and episodes --------------------------------------------------------------------
    def _context(self, scene_id: str) -> SceneContext:
        if scene_id not in self._contexts:
            from ..episodes.resolve import load_episode_scene

            meta = self._meta
            if meta is None:
                raise RuntimeError("this env draws its episodes on the fly; it has no scene list")
            key = (meta.scenes[scene_id]["sha256"], meta.spec)
            if key not in _CONTEXTS:
                scene = load_episode_scene(
                    meta, scene_id, scenes_dir=self.scenes_dir, episodes_path=self._episodes_path
                )
                _CONTEXTS[key] = SceneContext.from_scene(
                    scene, meta.spec, cache=CacheSettings.from_env()
                )
            self._contexts[scene_id] = _CONTEXTS[key]
        return self._contexts[scene_id]

    def preload_scenes(self) -> int:
        """Build every scene of the episode file now (grid, Embree scene) rather than at its
        first episode; returns how many. (Vector envs: ``venv.env_method("preload_scenes")``.)"""
        for scene_id in sorted({e.scene_id for e in self._episodes}):
            self._context(scene_id)
        return len(self._contexts)

    def _ceiling_variants(self, context: SceneContext) -> list[SceneContext]:
        key = ("ceilings", context.scene.sha256, context.spec, self.ceilings)
        if key not in _CONTEXTS:
            if self.ceilings is None:
                raise RuntimeError("this env shows the scenes as they are")
            _CONTEXTS[key] = ceiling_variant_contexts(context, self.ceilings)
        return _CONTEXTS[key]

    def _distance_to_target(self, context: SceneContext, episode: Episode) -> np.ndarray:
        key = episode.episode_id
        if key not in self._fields:
            from ..geodesics import distance_field
            from ..groundtruth import navigation_goal

            goal = navigation_goal(context.grid, episode.target_position[:2])
            self._fields[key] = distance_field(context.grid, goal).astype(np.float32)
            if len(self._fields) > _FIELD_CACHE:
                self._fields.popitem(last=False)
        return self._fields[key]

    @property
    def current_sim(self) -> EpisodeSim:
        """The simulator of the running episode (``sim``, once reset() or prepare_reset() ran)."""
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        return self.sim

    @property
    def episode_count(self) -> int:
        """How many episodes the episode file holds (0 for an env drawing them on the fly)."""
        return len(self._episodes)

    @property
    def target_distance_field(self) -> np.ndarray:
        """float32 [H, W]: the geodesic distance (m) of every cell to the running episode's
        navigation goal (``pointnav`` only: its reward's field; inf where unreachable)."""
        if self.task != "pointnav" or self.sim is None:
            raise RuntimeError("the distance field exists for a running pointnav episode")
        return self._field

    def _current(self) -> tuple[EpisodeSim, Episode | TourEpisode]:
        """The simulator and episode of the running episode."""
        if self.sim is None or self.episode is None:
            raise RuntimeError("call reset() before step()")
        return self.sim, self.episode

    def _geodesic(self, xy: np.ndarray) -> float:
        (r,), (c,) = self._current()[0].context.grid.world_to_cell(
            np.asarray(xy, float).reshape(1, 2)
        )
        value = float(self._field[r, c])
        return value if np.isfinite(value) else float(np.hypot(*(self._target_xy - xy))) + 10.0

    # -- gymnasium API ----------------------------------------------------------------------
    # reset() and step() are each two halves around the simulator, public so that
    # sos_bench.learn.vecenv can step many envs with one batched simulator call between them.

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict, dict]:
        self.prepare_reset(seed=seed, options=options)
        return self.finish_reset(self._current()[0].reset())

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        self.prepare_step()
        return self.finish_step(*self._current()[0].step(action))

    def prepare_reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> None:
        """The first half of reset(): the next episode chosen and its simulator (``self.sim``)
        made; the simulator's reset is the caller's."""
        super().reset(seed=seed)
        options = options or {}
        episode: Episode | TourEpisode
        if self._live is not None:
            if "episode_id" in options or "episode_index" in options:
                raise ValueError(
                    "episode_id / episode_index need an episode file (episodes=); "
                    "this env draws its episodes on the fly"
                )
            episode, context = self._live.draw(self.np_random)
        elif "episode_id" in options:
            matches = [e for e in self._episodes if e.episode_id == options["episode_id"]]
            if not matches:
                raise ValueError(f"no episode {options['episode_id']!r}")
            episode = matches[0]
        elif "episode_index" in options:
            episode = self._episodes[int(options["episode_index"])]
        else:
            episode = self._episodes[int(self.np_random.integers(len(self._episodes)))]
        self.episode = episode
        if self._live is None:
            context = self._context(episode.scene_id)
        if self.ceilings is not None:
            variants = self._ceiling_variants(context)
            context = variants[int(self.np_random.integers(len(variants)))]
        success_test = None
        if self.tour:
            tour = cast("TourEpisode", episode)
            self._tour_targets = np.asarray(tour.target_positions[:, :2], np.float64)
            self._tour_goals = rewards.tour_target_goals(
                tour.tour_order, tour.first_seen_lengths, tour.tour_goals
            )
        else:
            single = cast("Episode", episode)
            self._target_xy = np.asarray(single.target_position[:2], np.float64)
        if self.task == "pointnav":
            self._field = self._distance_to_target(context, cast("Episode", episode))
            radius = rewards.POINTNAV_SUCCESS_RADIUS
            success_test = lambda pose: float(np.hypot(*(pose[:2] - self._target_xy))) <= radius  # noqa: E731
        self.sim = EpisodeSim(
            context,
            episode,
            self.mode,
            depth_resolution=self.depth_resolution,
            max_steps=self.max_steps,
            policy_name="agent",
            success_test=success_test,
            conditions=self.conditions,
            noise_seed=int(self.np_random.integers(2**63)) if self.conditions.noisy else 0,
        )

    def finish_reset(self, obs: dict) -> tuple[dict, dict]:
        """The second half of reset(), given the simulator's first observation."""
        sim, episode = self._current()
        start = sim.pose[:2]
        self._history = [start.copy(), start.copy(), start.copy()]  # 1, 2, 3 steps ago
        if self.task == "pointnav":
            self._last_geodesic = self._geodesic(start)
        self._seen_before = sim.seen
        if self.memory is not None:
            self.memory.reset()
        return self._env_observation(obs), {"episode_id": episode.episode_id}

    def _env_observation(self, obs: dict) -> dict:
        """The Gymnasium form of a harness observation, the memory updated with it."""
        out = to_env_observation(obs, self.target_normal, self.tour)
        if self.memory is not None:
            out[MEMORY_KEY] = self.memory.update(obs)
        return out

    def prepare_step(self) -> None:
        """The first half of step(action); the simulator's step is the caller's."""
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        self._prev_xy = self.sim.pose[:2]

    def finish_step(
        self, obs: dict, done: bool, info: dict
    ) -> tuple[dict, float, bool, bool, dict]:
        """The second half of step(): the reward of the simulator's step (obs, done, info)."""
        sim, episode = self._current()
        pose = sim.pose
        seen = sim.seen
        seen_now = int(np.count_nonzero(seen & ~self._seen_before))
        self._seen_before = seen
        if done and sim.outcome is not None:
            reward = rewards.terminal_reward(sim.outcome)
            info["reward_terms"] = {"terminal": reward}
            if self.tour:
                info["reward_terms"]["seen"] = rewards.tour_seen_bonus(seen_now)
                reward += info["reward_terms"]["seen"]
        elif self.task == "inspection":
            terms = rewards.inspection_reward_terms(
                self._prev_xy,
                pose[:2],
                pose[2],
                np.array(self._history),
                self._target_xy,
                cast("Episode", episode).inspection_goal[:2],
            )
            reward = float(sum(terms.values()))
            info["reward_terms"] = terms
        elif self.tour:
            terms = rewards.tour_reward_terms(
                self._prev_xy,
                pose[:2],
                pose[2],
                np.array(self._history),
                self._tour_targets,
                self._tour_goals,
                ~seen,
                seen_now,
            )
            reward = float(sum(terms.values()))
            info["reward_terms"] = terms
        else:
            d = self._geodesic(pose[:2])
            reward = rewards.pointnav_step_reward(self._last_geodesic, d)
            self._last_geodesic = d
            info["reward_terms"] = {"progress_and_slack": reward}
        if not done and self.collision_penalty:
            term = rewards.collision_term(bool(info.get("collided")), self.collision_penalty)
            info["reward_terms"]["collision"] = term
            reward += term
        self._history = [pose[:2].copy(), *self._history[:2]]
        info["episode_id"] = episode.episode_id
        return self._env_observation(obs), float(reward), bool(done), False, info


def _check_episode_kind(task: str, episodes: Sequence[Any], source: object) -> None:
    """DatasetError unless the episodes are of the task's kind: tour episodes (schema v3) for
    ``tour``, single-target ones for the other tasks."""
    tours = sum(1 for e in episodes if hasattr(e, "target_positions"))
    where = source if isinstance(source, (str, Path)) else "the episodes given"
    if task == "tour" and tours < len(episodes):
        raise DatasetError(
            f"{where}: the tour task (sos/InspectionTour-v1) needs tour episodes (schema v3, "
            "e.g. sos-bench generate --scene SCENE --targets K); these are single-target"
        )
    if task != "tour" and tours:
        raise DatasetError(
            f"{where}: holds tour episodes (schema v3); train them with the tour task "
            f"(sos/InspectionTour-v1, --task tour), not {task!r}"
        )


class PolicyView(gym.ObservationWrapper):
    """The environment's observations as the harness gives them to a plugin
    (``observation.harness_form``: ``target_angle`` a float, ``step`` an int), so that a policy
    written for ``sos-bench evaluate`` runs on the environment unchanged::

        env = PolicyView(gym.make("sos/Inspection-v1", episodes="eps.parquet"))
        obs, info = env.reset(seed=0)
        obs, reward, terminated, truncated, info = env.step(policy.act(obs))

    The observation space stays the Dict of arrays (what learning libraries read)."""

    def observation(self, observation: dict) -> dict:
        return harness_form(observation)


register_envs()
