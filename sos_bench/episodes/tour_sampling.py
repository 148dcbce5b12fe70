"""Sampling tour episodes (docs/spec.md "Tour episodes (sos-tour-v1)"), one scene at a time.

Episode i of a scene has K = targets[i mod len(targets)] targets and draws from
``numpy.random.default_rng(seed_i)``, seed_i from ``SeedSequence.spawn`` of the scene's sequence
as for single-target episodes (``sampling.py``), so one episode can be regenerated from its
``seed`` column and its index alone. Each attempt:

  1. S uniform over the free cells of the islands of at least ``min_island_area`` (the
     single-target rule, ``EpisodeSampler.draw_start``), start yaw uniform in [0, 2 pi);
  2. the K targets one after another, each by the single-target target rule (a point target: a
     cell centre of S's island and a height in the spec's band; a surface target: a point of a
     side or top and its approach point on S's island), drawn again (up to
     ``max_target_draws`` times, else the attempt starts over) until it passes, cheapest first:
       distance          min_distance <= ||S - T_k|| <= max_distance (floor plane)
       separation        ||T_j - T_k|| >= min_separation for every earlier T_j (floor plane)
       visible_at_start  T_k is observable from S with some yaw (S's cell is in G_k)
       no_goal           G_k has no free cell in S's island
     (surface targets: ``target_height`` and ``no_approach`` come first, as in sampling.py);
  3. the shortest tour: ``tours.shortest_tour_with_subsets``'s, or the nearest-first or the
     greedy tour where one of them is shorter (the programme chooses its legs' goals on the
     seeded fields, so a tour of the same order can be shorter by millimetres; the full set's
     subset length is then that tour's); the attempt starts over unless
     K * min_tour_length_per_target <= its length <= K * max_tour_length_per_target
     (``tour_length``).

The budget of an episode is ``max_steps = ceil(2 * tour_length / S_MAX) + 20 * K``
(``tour_step_budget``): twice the steps the tour needs at full stride, and 20 steps of turning
per target (a turn of up to 30 degrees is one step).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..grid import Grid
from ..raycast import RayCaster
from ..scenes.scene import Scene
from ..seeded_fields import CentreGraph, centre_graph
from ..seeds import spawn_seeds
from ..sim import S_MAX
from ..spec import DEFAULT_SPEC, Spec
from ..surface import DEFAULT_SURFACE, POINT, SURFACE, TARGET_KINDS
from ..tours import greedy_tour, nearest_first_tour, shortest_tour_parts
from ..visibility import GEOMETRIC, candidate_set
from .sampling import EpisodeSampler, NoEpisodeError, SamplingParameters
from .tour_schema import MAX_TOUR_TARGETS, TourEpisode

TOUR_REJECTION_RULES = (
    "distance",
    "separation",
    "visible_at_start",
    "no_goal",
    "tour_length",
)
SURFACE_TOUR_REJECTION_RULES = ("target_height", "no_approach", *TOUR_REJECTION_RULES)
"""The rules of surface-target tours, in the order they are checked."""

TURN_STEPS_PER_TARGET = 20
"""Steps of the budget per target for turning (``tour_step_budget``)."""


def tour_step_budget(tour_length: float, target_count: int) -> int:
    """max_steps of a tour episode: ceil(2 * tour_length / S_MAX) + 20 * K."""
    return math.ceil(2.0 * tour_length / S_MAX) + TURN_STEPS_PER_TARGET * target_count


def tour_ground_truth(
    grid: Grid,
    start_xy: np.ndarray,
    positions: np.ndarray,
    goal_sets: Sequence[np.ndarray],
    *,
    graph: CentreGraph | None = None,
) -> dict[str, Any] | None:
    """The ground truth of a tour episode from its start S (x, y), its targets (positions
    [K, 3]) and their candidate sets G_k (bool [H, W]): the ``TourEpisode`` fields from
    ``euclidean_distances`` to ``max_steps`` by name (module docstring, step 3, and the budget).
    ``graph`` is the centre graph of S's island (``centre_graph``) the sampler passes. None when
    a G_k has no free cell in S's island. The sampler and ``sos-bench verify`` both call this."""
    result = shortest_tour_parts(grid, start_xy, goal_sets, graph=graph)
    if result is None:
        return None
    programme, subsets, fields = result
    # the programme's fields: the nearest-first tour's one-target fields, the greedy legs'
    # guesses of their lengths (speed only: the same tours)
    naive = nearest_first_tour(grid, start_xy, goal_sets, positions, graph=graph, fields=fields)
    greedy = greedy_tour(grid, start_xy, goal_sets, reach_fields=fields)
    assert naive is not None and greedy is not None
    # the programme's tour unless another is shorter (its legs' goals are chosen on the
    # seeded fields: a tour of the same order can be shorter by millimetres)
    tour = min((programme, naive, greedy), key=lambda t: t.length)
    subsets = (*subsets[:-1], tour.length)
    return {
        "euclidean_distances": np.hypot(*(positions[:, :2] - start_xy).T),
        "visible_cell_counts": tuple(int(g.sum()) for g in goal_sets),
        "tour_path": tour.points,
        "tour_length": tour.length,
        "tour_order": tour.order,
        "tour_goals": tour.goal_points,
        "first_seen_lengths": np.array(tour.first_seen),
        "subset_tour_lengths": np.array(subsets),
        "nearest_first_order": naive.order,
        "nearest_first_path": naive.points,
        "nearest_first_length": naive.length,
        "greedy_order": greedy.order,
        "greedy_path": greedy.points,
        "greedy_length": greedy.length,
        "max_steps": tour_step_budget(tour.length, len(goal_sets)),
    }


@dataclass(frozen=True)
class TourSamplingParameters:
    targets: tuple[int, ...] = (2, 3, 4, 5)
    """K per episode, cycled by the episode's index within its scene."""
    min_distance: float = 1.5
    """m: smallest floor-plane distance S - T_k."""
    max_distance: float = 8.0
    """m: largest floor-plane distance S - T_k."""
    min_separation: float = 2.0
    """m: smallest floor-plane distance between two targets."""
    min_tour_length_per_target: float = 1.0
    """m: the shortest tour is at least K times this long."""
    max_tour_length_per_target: float = 4.0
    """m: the shortest tour is at most K times this long."""
    min_island_area: float = 1.0
    """m^2: islands smaller than this are never sampled."""
    max_attempts: int = 500
    """Attempts (each a new S) per episode before the scene is declared unable to give one."""
    max_target_draws: int = 200
    """Draws of one target within an attempt before the attempt starts over."""
    target_kind: str = POINT
    """``point`` or ``surface`` (docs/spec.md section 16), for every target."""

    def __post_init__(self) -> None:
        targets = tuple(int(k) for k in self.targets)
        object.__setattr__(self, "targets", targets)
        if not targets or not all(1 <= k <= MAX_TOUR_TARGETS for k in targets):
            raise ValueError(
                f"targets must be a non-empty list of counts from 1 to {MAX_TOUR_TARGETS}, "
                f"got {list(targets)}"
            )
        if not 0 <= self.min_distance <= self.max_distance:
            raise ValueError("need 0 <= min_distance <= max_distance")
        if not self.min_separation >= 0:
            raise ValueError("need min_separation >= 0")
        if not 0 <= self.min_tour_length_per_target <= self.max_tour_length_per_target:
            raise ValueError("need 0 <= min_tour_length_per_target <= max_tour_length_per_target")
        if self.max_attempts < 1 or self.max_target_draws < 1:
            raise ValueError("max_attempts and max_target_draws must be >= 1")
        if self.target_kind not in TARGET_KINDS:
            raise ValueError(f"target_kind must be one of {', '.join(TARGET_KINDS)}")

    def to_dict(self) -> dict:
        """The parameters as recorded (surface tours also record the surface constants)."""
        data = asdict(self)
        data["targets"] = list(self.targets)
        if self.target_kind == SURFACE:
            data["surface"] = DEFAULT_SURFACE.to_dict()
        return data

    @property
    def rejection_rules(self) -> tuple[str, ...]:
        return SURFACE_TOUR_REJECTION_RULES if self.target_kind == SURFACE else TOUR_REJECTION_RULES

    def target_count(self, index: int) -> int:
        """K of the scene's episode ``index``."""
        return self.targets[index % len(self.targets)]


class TourSampler:
    """Draws tour episodes in one scene; holds the grid, the ray caster and the centre graphs
    of the islands sampled (built once per island)."""

    def __init__(
        self,
        scene: Scene,
        grid: Grid,
        params: TourSamplingParameters = TourSamplingParameters(),
        spec: Spec = DEFAULT_SPEC,
        caster: RayCaster | None = None,
    ) -> None:
        self.scene, self.grid, self.params, self.spec = scene, grid, params, spec
        single = SamplingParameters(
            min_island_area=params.min_island_area, target_kind=params.target_kind
        )
        self.single = EpisodeSampler(scene, grid, single, spec, caster)
        self.caster = self.single.caster
        self.rejections: Counter = Counter({rule: 0 for rule in params.rejection_rules})
        self._graphs: dict[int, tuple[np.ndarray, CentreGraph]] = {}

    def sample(self, episode_id: str, split: str, seed: int, target_count: int) -> TourEpisode:
        """One episode of ``target_count`` targets drawn from default_rng(seed); raises
        NoEpisodeError after max_attempts."""
        p = self.params
        self.single.check_can_sample()
        rng = np.random.default_rng(seed)
        for _ in range(p.max_attempts):
            episode = self._attempt(rng, target_count, episode_id, split, seed)
            if episode is not None:
                return episode
        counts = ", ".join(f"{k}: {v}" for k, v in self.rejections.items())
        raise NoEpisodeError(
            f"{self.scene.source}: no tour of {target_count} targets found in {p.max_attempts} "
            f"attempts (rejections so far: {counts}); the scene may be too small for targets "
            f"{p.min_distance}-{p.max_distance} m from the start and {p.min_separation} m apart"
        )

    def _attempt(
        self, rng: np.random.Generator, k: int, episode_id: str, split: str, seed: int
    ) -> TourEpisode | None:
        grid, p = self.grid, self.params
        s_cell = self.single.draw_start(rng)
        yaw = float(rng.uniform(0.0, 2.0 * np.pi))
        s_xy = grid.cell_centers(*s_cell)
        island, graph = self._island(s_cell)
        targets: list[np.ndarray] = []
        normals: list[np.ndarray | None] = []
        sets: list[np.ndarray] = []
        for _ in range(k):
            for _ in range(p.max_target_draws):
                drawn = self._draw_target(rng, s_cell, s_xy, island, targets)
                if drawn is not None:
                    break
            else:
                return None
            targets.append(drawn[0])
            normals.append(drawn[1])
            sets.append(drawn[2])
        positions = np.array(targets)
        truth = tour_ground_truth(grid, s_xy, positions, sets, graph=graph)
        if truth is None:  # every G_k has a cell in S's island: an internal error
            raise NoEpisodeError(f"{self.scene.source}: internal error: no tour")
        length = truth["tour_length"]
        if not k * p.min_tour_length_per_target <= length <= k * p.max_tour_length_per_target:
            self.rejections["tour_length"] += 1
            return None
        return TourEpisode(
            episode_id=episode_id,
            scene_id=self.scene.scene_id,
            split=split,
            start_position=np.array([s_xy[0], s_xy[1], grid.floor_height]),
            start_yaw=yaw,
            target_positions=positions,
            target_kinds=tuple(POINT if n is None else SURFACE for n in normals),
            target_normals=np.array([np.zeros(3) if n is None else n for n in normals]),
            seed=seed,
            **truth,
        )

    def _island(self, s_cell: tuple[int, int]) -> tuple[np.ndarray, CentreGraph]:
        """S's island (bool [H, W]) and its centre graph, built once per island."""
        label = int(self.grid.islands[s_cell])
        if label not in self._graphs:
            island = self.grid.islands == label
            self._graphs[label] = (island, centre_graph(self.grid, island))
        return self._graphs[label]

    def _draw_target(
        self,
        rng: np.random.Generator,
        s_cell: tuple[int, int],
        s_xy: np.ndarray,
        island: np.ndarray,
        earlier: list[np.ndarray],
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray] | None:
        """One draw of a target: (T, its normal or None, G_k), or None with the rule it failed
        counted (module docstring, step 2)."""
        p, grid, spec = self.params, self.grid, self.spec
        normal: np.ndarray | None = None
        if p.target_kind == SURFACE:
            target, normal = self.single.draw_surface_target(rng)
            approach = self.single.surface_approach(target, normal, s_cell)
            if isinstance(approach, str):
                self._reject(approach)
                return None
        else:
            target, _ = self.single.draw_point_target(rng, s_cell)
        if not p.min_distance <= float(np.hypot(*(target[:2] - s_xy))) <= p.max_distance:
            self._reject("distance")
            return None
        if any(np.hypot(*(target[:2] - t[:2])) < p.min_separation for t in earlier):
            self._reject("separation")
            return None
        # S alone first (the rule of G, for one point): most visible targets cost no G
        if GEOMETRIC.observable_facing(
            self.caster, s_xy[None], target, grid.floor_height, spec, normal
        )[0]:
            self._reject("visible_at_start")
            return None
        goal_set = candidate_set(grid, self.caster, target, spec, None, normal)
        if goal_set[s_cell]:
            self._reject("visible_at_start")
            return None
        if not (goal_set & island).any():
            self._reject("no_goal")
            return None
        return target, normal, goal_set

    def _reject(self, rule: str) -> None:
        self.rejections[rule] += 1


def sample_scene_tours(
    scene: Scene,
    grid: Grid,
    count: int,
    scene_sequence: np.random.SeedSequence,
    split: str,
    params: TourSamplingParameters = TourSamplingParameters(),
    spec: Spec = DEFAULT_SPEC,
) -> tuple[list[TourEpisode], dict]:
    """``count`` tour episodes of one scene (episode i with ``params.target_count(i)`` targets)
    and the rejection counts per rule."""
    sampler = TourSampler(scene, grid, params, spec)
    seeds = spawn_seeds(scene_sequence, count)
    episodes = [
        sampler.sample(f"{scene.scene_id}:{i:04d}", split, seed, params.target_count(i))
        for i, seed in enumerate(seeds)
    ]
    return episodes, dict(sampler.rejections)
