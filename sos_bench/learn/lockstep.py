"""SosEnvs stepped together (one batched simulator call per step, sos_bench.batchsim, as
SosVecEnv does), the student network's actions on their observations, and the point-goal
success of a policy over episodes of an env's file (DAgger's val probe; docs/training.md
measures any network file with it)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..batchsim import reset_many, step_many
from ..memory import MEMORY_KEY
from ..modes import Outcome

if TYPE_CHECKING:
    from .envs import SosEnv
    from .network import PolicyNetwork

OBSERVATION_ARRAYS = ("depth", "target_vector", "target_angle", "prev_actions")
"""The network's observation inputs (the memory apart), in its argument order."""


def start_episodes(
    envs: Sequence[SosEnv],
    episode_indices: Sequence[int] | np.ndarray,
    seeds: Sequence[int] | np.ndarray | None = None,
) -> list[dict]:
    """Reset envs[k] to episode episode_indices[k] (one batched call), each env seeded with
    seeds[k] (its ceiling variant; default: the episode index); their observations."""
    seeds = episode_indices if seeds is None else seeds
    for env, index, seed in zip(envs, episode_indices, seeds, strict=True):
        env.prepare_reset(seed=int(seed), options={"episode_index": int(index)})
    observations = reset_many([env.current_sim for env in envs])
    return [env.finish_reset(obs)[0] for env, obs in zip(envs, observations, strict=True)]


def step_envs(envs: Sequence[SosEnv], actions: np.ndarray) -> list[dict]:
    """One step of every env (one batched call); their observations."""
    for env in envs:
        env.prepare_step()
    results = step_many([env.current_sim for env in envs], actions)
    return [env.finish_step(*result)[0] for env, result in zip(envs, results, strict=True)]


def batch_arrays(observations: Sequence[dict]) -> dict[str, np.ndarray]:
    """The network's inputs of a list of env observations, stacked (float32); the memory too
    where the envs give one (``SosEnv(memory_cells=N)``)."""
    keys: tuple[str, ...] = OBSERVATION_ARRAYS
    if MEMORY_KEY in observations[0]:
        keys = (*keys, MEMORY_KEY)
    return {
        key: np.stack([np.asarray(o[key], dtype=np.float32) for o in observations]) for key in keys
    }


def student_actions(
    network: PolicyNetwork, observations: Sequence[dict], rng: np.random.Generator | None = None
) -> np.ndarray:
    """The student's actions [N, 3], clipped to the action box: its Gaussian's mean, or with
    ``rng`` a sample of the Gaussian (as ``ddppo`` acts, sos_bench.baselines.learned)."""
    import torch

    arrays = batch_arrays(observations)
    memory = torch.from_numpy(arrays[MEMORY_KEY]) if network.memory_cells else None
    with torch.no_grad():
        inputs = (torch.from_numpy(arrays[key]) for key in OBSERVATION_ARRAYS)
        mean = network(*inputs, memory)
    action = mean.numpy().astype(np.float64)
    if rng is not None:
        std = np.exp(network.log_std.detach().numpy().astype(np.float64))
        action = action + std * rng.standard_normal(action.shape)
    return np.clip(action, [0.0, 0.0, -1.0], [1.0, 1.0, 1.0])


def acting_student(
    network: PolicyNetwork,
    rng: np.random.Generator | None,
    envs: Sequence[SosEnv],
    observations: Sequence[dict],
) -> np.ndarray:
    """``pointgoal_success``'s act: the student's actions (sampled with rng, else the mean)."""
    return student_actions(network, observations, rng)


def depth_limit(env: SosEnv) -> float:
    """The max_depth of the env's depth images (m)."""
    from gymnasium import spaces

    return float(cast(spaces.Dict, env.observation_space)["depth"].high.max())  # type: ignore[attr-defined]


def pointgoal_success(envs: Sequence[SosEnv], act: Any, episode_indices: Sequence[int]) -> float:
    """The fraction of the episodes (indices into the envs' episode file) that end in success
    (within 0.2 m of the target) when ``act(envs_running, observations) -> actions [N, 3]``
    acts; the episodes run in lockstep, len(envs) at a time."""
    queue = list(episode_indices)
    slots: list[int] = []  # env index of every running episode
    observations: dict[int, dict] = {}
    successes = 0

    def fill() -> None:
        free = [k for k in range(len(envs)) if k not in slots][: len(queue)]
        if not free:
            return
        fresh = start_episodes([envs[k] for k in free], [queue.pop(0) for _ in free])
        for k, obs in zip(free, fresh, strict=True):
            slots.append(k)
            observations[k] = obs

    fill()
    while slots:
        running = [envs[k] for k in slots]
        actions = act(running, [observations[k] for k in slots])
        for k, obs in zip(slots, step_envs(running, actions), strict=True):
            observations[k] = obs
        for k in list(slots):
            sim = envs[k].current_sim
            if sim.done:
                successes += int(sim.outcome is Outcome.SUCCESS)
                slots.remove(k)
        fill()
    return successes / max(len(episode_indices), 1)


def spread_indices(n: int, limit: int | None) -> list[int]:
    """``limit`` indices spread evenly over range(n) (all of them when limit is None)."""
    if limit is None or limit >= n:
        return list(range(n))
    return sorted({round(float(v)) for v in np.linspace(0, n - 1, limit)})
