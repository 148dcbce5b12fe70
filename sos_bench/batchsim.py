"""Batched stepping: many episodes advanced together, by the rules of ``sos_bench.sim``.

``reset_many(sims)`` and ``step_many(sims, actions)`` do for a list of ``EpisodeSim`` what
``sim.reset()`` and ``sim.step(action)`` do for one, with the same numbers bit for bit: the
motion and collisions of each episode are computed alone (cheap, exact scalar geometry), and
the two costly parts are batched: the visibility test of every unseen target of every episode
of a scene (and rule) is one Embree query, and the depth images of every episode of a scene at
one resolution are one Embree call, in which a pose that several episodes share is rendered
once. The episodes may mix scenes, collision modes, resolutions and numbers of targets. Each
episode's numbers do not depend on what else is in the batch (``tests/test_batchsim.py`` checks
every mode, collisions and slides included).

Finished episodes are the caller's business: leave them out of the next call (evaluation) or
replace them by new ones and reset those (training).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal, overload

import numpy as np
import numpy.typing as npt

from .sim import EpisodeSim

__all__ = ["reset_many", "step_many"]


def reset_many(sims: Sequence[EpisodeSim]) -> list[dict]:
    """``[sim.reset() for sim in sims]``, batched: the first observation of each episode."""
    for sim in sims:
        sim.start()
    _settle(sims)
    return _observe(sims)


@overload
def step_many(
    sims: Sequence[EpisodeSim],
    actions: Sequence[npt.ArrayLike] | np.ndarray,
    *,
    observe_done: Literal[True] = True,
) -> list[tuple[dict, bool, dict]]: ...


@overload
def step_many(
    sims: Sequence[EpisodeSim],
    actions: Sequence[npt.ArrayLike] | np.ndarray,
    *,
    observe_done: Literal[False],
) -> list[tuple[dict | None, bool, dict]]: ...


def step_many(
    sims: Sequence[EpisodeSim],
    actions: Sequence[npt.ArrayLike] | np.ndarray,
    *,
    observe_done: bool = True,
) -> list[tuple[dict, bool, dict]] | list[tuple[dict | None, bool, dict]]:
    """``[sim.step(a) for sim, a in zip(sims, actions)]``, batched: (observation, done, info)
    of each episode. ``actions``: one action per episode (e.g. float [N, 3]). None of the
    episodes may be over. ``observe_done=False``: no observation (None) for an episode this
    step ended, whose last frame nobody reads (evaluation): one render fewer per episode."""
    if len(actions) != len(sims):
        raise ValueError(f"{len(sims)} episodes but {len(actions)} actions")
    for sim, action in zip(sims, actions, strict=True):
        sim.move(action)
    infos = _settle(sims)
    watched = [k for k, sim in enumerate(sims) if observe_done or not sim.done]
    observations: list[dict | None] = [None] * len(sims)
    for k, obs in zip(watched, _observe([sims[k] for k in watched]), strict=True):
        observations[k] = obs
    return [(obs, sim.done, info) for obs, sim, info in zip(observations, sims, infos, strict=True)]


def _settle(sims: Sequence[EpisodeSim]) -> list[dict]:
    """settle() every episode, with one visibility query per scene (and rule) for those that
    need it: one row per unseen target of each (a single-target episode is one row)."""
    verdicts: list[bool | np.ndarray] = [False] * len(sims)
    by_context: dict[tuple[int, str], list[int]] = {}
    for k, sim in enumerate(sims):
        if not sim.awaits_visibility:
            continue
        if sim.uses_visibility_rule:
            by_context.setdefault((id(sim.context), sim.visibility.name), []).append(k)
        else:
            verdicts[k] = sim.targets_observable()
    for members in by_context.values():
        context = sims[members[0]].context
        unseen = {k: sims[k].unseen_targets for k in members}
        rows = [(k, t) for k in members for t in unseen[k]]
        targets = {k: sims[k].targets for k in members}
        surface = any(targets[k].surface[unseen[k]].any() for k in members)
        poses = {k: sims[k].pose for k in members}
        seen = sims[members[0]].visibility.observable(
            context.caster,
            np.stack([poses[k] for k, _ in rows]),
            np.stack([targets[k].positions[t] for k, t in rows]),
            float(context.grid.floor_height),
            context.spec,
            np.stack([targets[k].normals[t] for k, t in rows]) if surface else None,
        )
        for k in members:
            verdicts[k] = np.zeros(targets[k].count, dtype=bool)
        for (k, t), verdict in zip(rows, seen, strict=True):
            verdicts[k][t] = bool(verdict)  # type: ignore[index]
    return [sim.settle(verdict) for sim, verdict in zip(sims, verdicts, strict=True)]


def _observe(sims: Sequence[EpisodeSim]) -> list[dict]:
    """The observation of every episode, with one render call per camera (scene, resolution);
    none for a simulator without one (``render_depth=False``: no ``depth`` in its observation)."""
    depths: list = [None] * len(sims)
    by_camera: dict[int, list[int]] = {}
    for k, sim in enumerate(sims):
        if sim.camera is not None:
            by_camera.setdefault(id(sim.camera), []).append(k)
    for members in by_camera.values():
        # a pose several episodes share (the modes of one episode follow the same path until
        # the first contact) is rendered once; each episode gets its own copy of the image
        keys = {k: np.asarray(sims[k].pose, dtype=np.float64).tobytes() for k in members}
        first: dict[bytes, int] = {}
        for k in members:
            first.setdefault(keys[k], k)
        distinct = list(first.values())
        camera = sims[distinct[0]].camera
        assert camera is not None  # only simulators with a camera are grouped
        images = camera.render(np.stack([sims[k].pose for k in distinct]))
        rendered = dict(zip(distinct, images, strict=True))
        for k in members:
            source = first[keys[k]]
            depths[k] = rendered[source] if source == k else rendered[source].copy()
    return [sim.observation(depth) for sim, depth in zip(sims, depths, strict=True)]
