"""Evaluation of tour episodes (issue 29): their results rows and the order regret's reference.

``evaluate`` runs tour episodes (``TourEpisode``, schema v3) through its one episode loop;
this module holds what only tours need: ``tour_row`` (the row of a finished tour episode,
``results.TOUR_ROW_KEYS``), ``TourOrders`` (``tours.ordered_tour`` of an episode in the order
its targets were seen, for the order regret) and ``check_tour_conditions``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .conditions import Conditions
from .context import SceneContext
from .episodes.tour_schema import TourEpisode
from .errors import SosBenchError
from .metrics import order_regret, ppl, progress, seen_tour_length, tour_spl
from .seeded_fields import CentreGraph, centre_graph
from .tours import ordered_tour
from .visibility import candidate_set

if TYPE_CHECKING:
    from .episodes.schema import Episode
    from .sim import EpisodeSim

__all__ = ["OrderedLength", "TourOrders", "check_tour_conditions", "tour_row"]


OrderedLength = Callable[[Sequence[int]], float]
"""The length (m) of the shortest tour of an episode serving its targets in the given order."""


class TourOrders:
    """The order regret's reference: ``tours.ordered_tour`` of a tour episode in a given order,
    on the scene's grid (the targets' candidate sets by the geometric rule, the centre graph of
    the start's island built once per island). The episode's own ``tour_order`` is its
    ``tour_length`` (no new tour). A few episodes' sets are kept (LRU) and each length once."""

    KEPT = 4
    """Episodes whose candidate sets are kept."""

    def __init__(self, context: SceneContext) -> None:
        self.context = context
        self._graphs: dict[int, CentreGraph] = {}
        self._sets: dict[str, list[np.ndarray]] = {}
        self._lengths: dict[tuple[str, tuple[int, ...]], float] = {}

    def length(self, episode: TourEpisode, order: Sequence[int]) -> float:
        order = tuple(int(k) for k in order)
        if order == tuple(episode.tour_order):
            return float(episode.tour_length)
        key = (episode.episode_id, order)
        if key not in self._lengths:
            grid, start = self.context.grid, np.asarray(episode.start_position[:2])
            (row,), (col,) = grid.world_to_cell(start[None])
            island = int(grid.islands[row, col])
            if island not in self._graphs:
                self._graphs[island] = centre_graph(grid, grid.islands == island)
            tour = ordered_tour(
                grid, start, self._goal_sets(episode), order, graph=self._graphs[island]
            )
            if tour is None:
                raise SosBenchError(
                    f"episode {episode.episode_id!r}: a target's candidate set is not "
                    "reachable from the start on this grid (another scene or spec?)"
                )
            self._lengths[key] = float(tour.length)
        return self._lengths[key]

    def _goal_sets(self, episode: TourEpisode) -> list[np.ndarray]:
        sets = self._sets.pop(episode.episode_id, None)
        if sets is None:
            ctx = self.context
            sets = [
                candidate_set(ctx.grid, ctx.caster, target, ctx.spec, normal=normal)
                for target, normal in zip(
                    episode.target_positions, episode.target_surface_normals, strict=True
                )
            ]
        self._sets[episode.episode_id] = sets  # most recent last
        while len(self._sets) > self.KEPT:
            self._sets.pop(next(iter(self._sets)))
        return sets

    def of(self, episode: Episode | TourEpisode) -> OrderedLength | None:
        """The episode's OrderedLength (None for a single-target episode)."""
        if not isinstance(episode, TourEpisode):
            return None
        return functools.partial(self.length, episode)


def tour_row(
    sim: EpisodeSim,
    episode: TourEpisode,
    keep_trajectory: bool,
    ordered_length: OrderedLength | None = None,
) -> dict:
    """The results row of a finished tour episode (``episode_row``)."""
    p, success = float(sim.path_length), bool(sim.success)
    seen, k = sim.seen, sim.target_count
    count = int(seen.sum())
    fraction = float(progress([count], [k])[0])
    spl_tour = float(tour_spl([success], [episode.tour_length], [p])[0])
    regret = None
    if success:
        if ordered_length is None:
            ordered_length = TourOrders(sim.context).of(episode)
        assert ordered_length is not None
        length = ordered_length(sim.seen_order)
        regret = float(order_regret([length], [episode.tour_length])[0])
    row = {
        "episode_id": episode.episode_id,
        "scene_id": episode.scene_id,
        "mode": sim.mode.value,
        "success": success,
        "spl": spl_tour,
        "soft_spl": None,
        "path_length": p,
        "steps": int(sim.steps),
        "collisions": int(sim.collisions),
        "outcome": sim.outcome.value if sim.outcome is not None else None,
        "target_count": k,
        "targets_seen": count,
        "seen_order": list(sim.seen_order),
        "first_seen_steps": list(sim.first_seen_steps),
        "progress": fraction,
        "tour_spl": spl_tour,
        "ppl": float(
            ppl([fraction], [seen_tour_length(episode.subset_tour_lengths, seen)], [p])[0]
        ),
        "order_regret": regret,
        "max_steps": int(sim.max_steps),
    }
    if keep_trajectory:
        row["trajectory"] = np.asarray(sim.trajectory, dtype=float).tolist()
    return row


def check_tour_conditions(
    episodes: Iterable[Episode | TourEpisode], conditions: Conditions, where: str | Path
) -> None:
    """SosBenchError (one line) for tour episodes under a visibility rule other than the
    geometric one: their ground truth (the shortest tour, its subsets) is that rule's."""
    if conditions.rule.geometric:
        return
    tour = next((e for e in episodes if isinstance(e, TourEpisode)), None)
    if tour is not None:
        raise SosBenchError(
            f"{where}: episode_id {tour.episode_id!r} is a tour episode: tours are evaluated "
            f"under the geometric visibility rule only, not --visibility {conditions.rule.name}"
        )
