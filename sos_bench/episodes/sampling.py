"""Sampling start/target pairs with ground truth (paper Sec. IV-A), one scene at a time.

An episode is drawn by rejection from uniform pairs, with hard bounds, as in the paper:
S uniform over the navigable cells of the islands of at least ``min_island_area``, T uniform
over the navigable cells of S's island (both at cell centres); T's height uniform in
[target_height_min, target_height_max] above the floor; then the rules, cheapest first:

  distance        min_distance <= ||S - T|| (floor plane) <= max_distance
  ratio           min_ratio <= geodesic(S, T) / ||S - T|| <= max_ratio
  visible_at_start  T is observable from S with some yaw (the episode would be solved at step 0)
  no_goal         G is empty or not reachable from S
  never_visible   no point of the navigation path sees T (keeps every column finite)

With ``target_kind="surface"`` (docs/spec.md section 16) T is a point on a mesh face, uniform
by area over the sides and tops of the scene within the height band (``surface.surface_faces``),
and every rule that uses T's floor position uses its approach point A instead (S and A on the
same island); two more rules come first: ``target_height`` (the point drawn on its face lies
outside the band) and ``no_approach`` (no navigable cell of S's island near the point in front
of the face).

The ratio is first checked on the fast-marching field from S and finally on the navigation
polyline's length (the stored geodesic_distance), so every stored row obeys the bounds.
Start yaw is uniform in [0, 2 pi). Each episode k of a scene draws from its own
``numpy.random.default_rng(seed_k)``, seed_k from ``SeedSequence.spawn`` of the scene's sequence,
so one episode can be regenerated from its ``seed`` column alone.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt

from ..errors import SosBenchError
from ..geodesics import distance_field
from ..grid import Grid, window_around
from ..groundtruth import GroundTruth, ground_truth
from ..raycast import RayCaster
from ..scenes.scene import Scene
from ..seeds import spawn_seeds
from ..spec import DEFAULT_SPEC, Spec
from ..surface import (
    DEFAULT_SURFACE,
    POINT,
    SURFACE,
    TARGET_KINDS,
    approach_point,
    draw_surface_point,
    surface_faces,
)
from ..visibility import candidate_set
from .schema import Episode

REJECTION_RULES = ("distance", "ratio", "visible_at_start", "no_goal", "never_visible")
SURFACE_REJECTION_RULES = ("target_height", "no_approach", *REJECTION_RULES)
"""The rules of surface-target sampling, in the order they are checked."""
PRECHECK_FIRST = 1.15
"""The ratio pre-check first marches this many times the straight distance (the ratio of about
90 % of the pairs that reach it in sos-procedural-v2, 45 % in sos-procedural-v1's walled
rooms; speed only, never the result)..."""
PRECHECK_FIRST_SHARE = 0.7
"""... when at least this share of the scene's pairs were nearer (the first march costs about
0.6-0.7 of the second)."""


@dataclass(frozen=True)
class SamplingParameters:
    min_distance: float = 3.5
    max_distance: float = 4.5
    min_ratio: float = 1.1
    max_ratio: float = 1.5
    min_island_area: float = 1.0
    """m^2: islands smaller than this are never sampled."""
    max_attempts: int = 20000
    """Attempts per episode before the scene is declared unable to give one."""
    target_kind: str = POINT
    """``point`` (the paper's) or ``surface`` (docs/spec.md section 16)."""

    def __post_init__(self) -> None:
        if not 0 < self.min_distance <= self.max_distance:
            raise ValueError("need 0 < min_distance <= max_distance")
        if not 1.0 <= self.min_ratio <= self.max_ratio:
            raise ValueError("need 1 <= min_ratio <= max_ratio")
        if self.max_attempts < 1:
            raise ValueError("max_attempts must be >= 1")
        if self.target_kind not in TARGET_KINDS:
            raise ValueError(f"target_kind must be one of {', '.join(TARGET_KINDS)}")

    def to_dict(self) -> dict:
        """The parameters as recorded; point-target sampling records what it did before surface
        targets existed (the files and job keys stay the same), surface sampling also records
        the surface constants (surface.SurfaceSpec)."""
        data = asdict(self)
        if self.target_kind == POINT:
            del data["target_kind"]
        else:
            data["surface"] = DEFAULT_SURFACE.to_dict()
        return data

    @property
    def rejection_rules(self) -> tuple[str, ...]:
        return SURFACE_REJECTION_RULES if self.target_kind == SURFACE else REJECTION_RULES


class NoEpisodeError(SosBenchError):
    """A scene where no episode satisfying the rules could be found."""


def episode_from_ground_truth(
    gt: GroundTruth,
    *,
    episode_id: str,
    scene_id: str,
    split: str,
    start_xy: npt.ArrayLike,
    start_yaw: float,
    target: npt.ArrayLike,
    floor_height: float,
    seed: int,
    target_normal: npt.ArrayLike | None = None,
) -> Episode:
    """The Episode record of a start, a target and their ground truth (``groundtruth.GroundTruth``
    with an inspection and a navigation path). target_normal: n_T of a surface target, whose
    Euclidean distance is measured to its approach point (the navigation path's end)."""
    if gt.inspection is None or gt.navigation is None:
        raise ValueError("the ground truth has no inspection or no navigation path")
    s = np.asarray(start_xy, dtype=np.float64)
    t = np.asarray(target, dtype=np.float64)
    floor_goal = t[:2] if target_normal is None else gt.navigation.points[-1]
    euclid = float(np.hypot(*(floor_goal - s)))
    return Episode(
        episode_id=episode_id,
        scene_id=scene_id,
        split=split,
        start_position=np.array([s[0], s[1], floor_height]),
        start_yaw=start_yaw,
        target_position=t,
        euclidean_distance=euclid,
        geodesic_distance=gt.navigation.length,
        geodesic_ratio=gt.navigation.length / euclid if euclid > 0 else float("inf"),
        inspection_goal=np.array(
            [gt.inspection.goal_xy[0], gt.inspection.goal_xy[1], floor_height]
        ),
        inspection_path=gt.inspection.points,
        inspection_path_length=gt.inspection.length,
        navigation_path=gt.navigation.points,
        navigation_path_length=gt.navigation.length,
        navigation_visible_length=gt.navigation_visible_length,
        visible_cell_count=int(gt.goal_set.sum()),
        seed=seed,
        target_kind=POINT if target_normal is None else SURFACE,
        target_normal=np.zeros(3)
        if target_normal is None
        else np.asarray(target_normal, dtype=np.float64),
    )


class EpisodeSampler:
    """Draws episodes in one scene; holds the grid and the ray caster."""

    def __init__(
        self,
        scene: Scene,
        grid: Grid,
        params: SamplingParameters = SamplingParameters(),
        spec: Spec = DEFAULT_SPEC,
        caster: RayCaster | None = None,
    ) -> None:
        self.scene, self.grid, self.params, self.spec = scene, grid, params, spec
        self.caster = caster if caster is not None else RayCaster.from_scene(scene)
        areas = grid.island_areas()
        big = np.flatnonzero(areas >= params.min_island_area) + 1
        cells = np.isin(grid.islands, big) if len(big) else np.zeros(grid.shape, bool)
        self._rows, self._cols = np.nonzero(cells)
        self._island_cells = {
            int(k): np.flatnonzero(grid.islands[self._rows, self._cols] == k) for k in big
        }
        self._centres = grid.cell_centers(self._rows, self._cols)
        """World xy of the sampled cells' centres (grid.cell_centers of each, computed once)."""
        self.rejections: Counter = Counter({rule: 0 for rule in params.rejection_rules})
        self._faces = surface_faces(scene, spec) if params.target_kind == SURFACE else None
        self._island_masks: dict[int, np.ndarray] = {}
        self._first_hits = (0, 0)
        """Pre-checks whose distance was below the first march's limit, and pre-checks."""

    def sample(self, episode_id: str, split: str, seed: int) -> Episode:
        """One episode drawn from default_rng(seed); raises NoEpisodeError after max_attempts."""
        self.check_can_sample()
        attempt = self._attempt if self._faces is None else self._attempt_surface
        rng = np.random.default_rng(seed)
        for _ in range(self.params.max_attempts):
            episode = attempt(rng, episode_id, split, seed)
            if episode is not None:
                return episode
        counts = ", ".join(f"{k}: {v}" for k, v in self.rejections.items())
        raise NoEpisodeError(
            f"{self.scene.source}: no episode found in {self.params.max_attempts} attempts "
            f"(rejections so far: {counts}); the scene may be too small for start/target "
            f"distances of {self.params.min_distance}-{self.params.max_distance} m, or too open "
            f"for geodesic/Euclidean ratios of {self.params.min_ratio}-{self.params.max_ratio}"
        )

    def check_can_sample(self) -> None:
        """NoEpisodeError when the scene has no island to start in, or no face for a surface
        target."""
        if len(self._rows) == 0:
            raise NoEpisodeError(
                f"{self.scene.source}: no island of at least "
                f"{self.params.min_island_area} m^2 of navigable space"
            )
        if self._faces is not None and len(self._faces) == 0:
            raise NoEpisodeError(
                f"{self.scene.source}: no wall, furniture side or top within the target "
                "height band to put a surface target on"
            )

    def draw_start(self, rng: np.random.Generator) -> tuple[int, int]:
        """S's cell: uniform over the free cells of the islands sampled (one draw)."""
        k = self._draw_start_index(rng)
        return (self._rows[k], self._cols[k])

    def _draw_start_index(self, rng: np.random.Generator) -> int:
        """``draw_start``'s draw: the index of S's cell in the sampled cells."""
        return int(rng.integers(len(self._rows)))

    def draw_point_target(
        self, rng: np.random.Generator, s_cell: tuple[int, int]
    ) -> tuple[np.ndarray, tuple[int, int]]:
        """A point target: world x, y, z of a cell centre uniform over S's island, its height
        uniform in the spec's band above the floor (two draws: the cell, the height); and the
        cell."""
        target, m = self._draw_point_target_index(rng, s_cell)
        return target, (self._rows[m], self._cols[m])

    def _draw_point_target_index(
        self, rng: np.random.Generator, s_cell: tuple[int, int]
    ) -> tuple[np.ndarray, int]:
        """``draw_point_target``'s draws: the target and the index of its cell."""
        grid, spec = self.grid, self.spec
        same = self._island_cells[int(grid.islands[s_cell])]
        m = int(same[int(rng.integers(len(same)))])
        t_xy = self._centres[m]
        height = float(rng.uniform(spec.target_height_min, spec.target_height_max))
        return np.array([t_xy[0], t_xy[1], grid.floor_height + height]), m

    def draw_surface_target(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """A surface target: a point and its face's unit normal, uniform by area over the
        scene's sides and tops (``surface.draw_surface_point``)."""
        assert self._faces is not None
        return draw_surface_point(self._faces, rng)

    def surface_approach(
        self, target: np.ndarray, normal: np.ndarray, s_cell: tuple[int, int]
    ) -> np.ndarray | str:
        """The approach point A of a surface target on S's island, or the rule it fails
        (``target_height``: outside the height band; ``no_approach``)."""
        grid, spec = self.grid, self.spec
        height = float(target[2]) - grid.floor_height
        if not spec.target_height_min <= height <= spec.target_height_max:
            return "target_height"
        island = int(grid.islands[s_cell])
        if island not in self._island_masks:
            self._island_masks[island] = grid.islands == island
        approach = approach_point(grid, target, normal, allowed=self._island_masks[island])
        return "no_approach" if approach is None else approach

    def _attempt(
        self, rng: np.random.Generator, episode_id: str, split: str, seed: int
    ) -> Episode | None:
        p, grid = self.params, self.grid
        k = self._draw_start_index(rng)
        s_cell = (self._rows[k], self._cols[k])
        target, m = self._draw_point_target_index(rng, s_cell)
        yaw = float(rng.uniform(0.0, 2.0 * np.pi))
        s_xy = self._centres[k].copy()
        t_xy = self._centres[m]
        euclid = float(np.hypot(*(t_xy - s_xy)))
        if not p.min_distance <= euclid <= p.max_distance:
            self._reject("distance")
            return None
        approx = self._precheck_distance(s_xy, euclid, (self._rows[m], self._cols[m]))
        # the FMM field is within ~0.5 % of the path length: a margin keeps borderline pairs
        if not p.min_ratio * 0.99 <= approx / euclid <= p.max_ratio * 1.01:
            self._reject("ratio")
            return None
        goal_set = self._goal_set_unless_seen_at_start(target, None, s_cell)
        if goal_set is None:
            return None
        gt = ground_truth(
            grid, self.caster, s_xy, target, self.spec, goal_set=goal_set, reach=approx
        )
        return self._accepted(gt, s_cell, euclid, yaw, target, None, episode_id, split, seed)

    def _precheck_distance(self, s_xy: np.ndarray, euclid: float, cell: tuple[int, int]) -> float:
        """The ratio pre-check's FMM distance from S to ``cell`` (inf beyond the limit the check
        reads). The field is that of the window around S (geodesics with ratio <= max_ratio stay
        within euclid * max_ratio of S: a window suffices), marched only as far as the check
        reads it: the values below are the full field's bit for bit, so the same attempts pass.
        First marched to PRECHECK_FIRST x euclid (most pairs are nearer: a fraction of the
        cost), then, when the cell is not reached, to the limit (the march to the first limit is
        the start of the march to the second, so a value found by the first is the second's);
        the first march is skipped while fewer than PRECHECK_FIRST_SHARE of the scene's pairs so
        far were that near (speed only: the value is the same either way)."""
        p, grid = self.params, self.grid
        window, (r0, c0) = window_around(grid, s_xy, p.max_distance * p.max_ratio + 0.5)
        at = (cell[0] - r0, cell[1] - c0)
        limit = p.max_ratio * 1.01 * euclid + grid.resolution
        first = PRECHECK_FIRST * euclid + grid.resolution
        hits, tries = self._first_hits
        if first < limit and (hits + 1) / (tries + 2) >= PRECHECK_FIRST_SHARE:
            value = float(distance_field(window, s_xy, limit=first)[at])
            if not np.isfinite(value):
                value = float(distance_field(window, s_xy, limit=limit)[at])
        else:
            value = float(distance_field(window, s_xy, limit=limit)[at])
        self._first_hits = (hits + int(value < first), tries + 1)
        return value

    def _goal_set_unless_seen_at_start(
        self, target: np.ndarray, normal: np.ndarray | None, s_cell: tuple[int, int]
    ) -> np.ndarray | None:
        """G of the target, or None with ``visible_at_start`` counted when S's cell is in it:
        the first rule after the ground truth (``_accepted``), tested before its paths are
        computed (the same episodes and counts, none of the paths of a rejected one)."""
        goal_set = candidate_set(self.grid, self.caster, target, self.spec, None, normal)
        if goal_set[s_cell]:
            self._reject("visible_at_start")
            return None
        return goal_set

    def _attempt_surface(
        self, rng: np.random.Generator, episode_id: str, split: str, seed: int
    ) -> Episode | None:
        """One attempt of surface-target sampling (module docstring; draws: S cell, the face,
        two barycentric numbers, yaw)."""
        p, grid, spec = self.params, self.grid, self.spec
        k = self._draw_start_index(rng)
        s_cell = (self._rows[k], self._cols[k])
        target, normal = self.draw_surface_target(rng)
        yaw = float(rng.uniform(0.0, 2.0 * np.pi))
        approach = self.surface_approach(target, normal, s_cell)
        if isinstance(approach, str):
            self._reject(approach)
            return None
        s_xy = self._centres[k].copy()
        euclid = float(np.hypot(*(approach - s_xy)))
        if not p.min_distance <= euclid <= p.max_distance:
            self._reject("distance")
            return None
        (ar,), (ac,) = grid.world_to_cell(approach[None])
        approx = self._precheck_distance(s_xy, euclid, (ar, ac))
        if not p.min_ratio * 0.99 <= approx / euclid <= p.max_ratio * 1.01:
            self._reject("ratio")
            return None
        goal_set = self._goal_set_unless_seen_at_start(target, normal, s_cell)
        if goal_set is None:
            return None
        gt = ground_truth(
            grid,
            self.caster,
            s_xy,
            target,
            spec,
            goal_set=goal_set,
            normal=normal,
            navigation_goal_xy=approach,
            reach=approx,
        )
        return self._accepted(gt, s_cell, euclid, yaw, target, normal, episode_id, split, seed)

    def _accepted(
        self,
        gt: GroundTruth,
        s_cell: tuple[int, int],
        euclid: float,
        yaw: float,
        target: np.ndarray,
        normal: np.ndarray | None,
        episode_id: str,
        split: str,
        seed: int,
    ) -> Episode | None:
        """The rules that follow the ground truth, for both target kinds (euclid: the straight
        distance from S to T's floor position or to the approach point); the episode, or None
        with the rejection counted."""
        p = self.params
        if gt.goal_set[s_cell]:
            self._reject("visible_at_start")
            return None
        if gt.navigation is None:
            self._reject("ratio")
            return None
        if not p.min_ratio <= gt.navigation.length / euclid <= p.max_ratio:
            self._reject("ratio")
            return None
        if gt.inspection is None:
            self._reject("no_goal")
            return None
        if not np.isfinite(gt.navigation_visible_length):
            self._reject("never_visible")
            return None
        return episode_from_ground_truth(
            gt,
            episode_id=episode_id,
            scene_id=self.scene.scene_id,
            split=split,
            start_xy=self.grid.cell_centers(*s_cell),
            start_yaw=yaw,
            target=target,
            floor_height=self.grid.floor_height,
            seed=seed,
            target_normal=normal,
        )

    def _reject(self, rule: str) -> None:
        self.rejections[rule] += 1


def sample_scene_episodes(
    scene: Scene,
    grid: Grid,
    count: int,
    scene_sequence: np.random.SeedSequence,
    split: str,
    params: SamplingParameters = SamplingParameters(),
    spec: Spec = DEFAULT_SPEC,
) -> tuple[list[Episode], dict]:
    """``count`` episodes of one scene and the rejection counts per rule."""
    sampler = EpisodeSampler(scene, grid, params, spec)
    seeds = spawn_seeds(scene_sequence, count)
    episodes = [
        sampler.sample(f"{scene.scene_id}:{k:04d}", split, seed) for k, seed in enumerate(seeds)
    ]
    return episodes, dict(sampler.rejections)
