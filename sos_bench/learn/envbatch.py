"""SosEnv instances stepped together: one batched simulator call per step (sos_bench.batchsim).

``SosEnvBatch`` is the one place that knows a vector env's step over SosEnv instances: every
env's ``prepare_step``, one ``step_many`` over their simulators, every env's ``finish_step``,
and the auto-reset of the envs whose episode ended (one ``reset_many``), with DummyVecEnv's
infos (``TimeLimit.truncated``; ``terminal_observation``: the last observation of the ended
episode). The in-process vector env (``vecenv.SosVecEnv``) and the worker processes of
``vecenv.SosProcessVecEnv`` (``workers``) both step through it, so the two give the same bits.

It imports neither stable-baselines3 nor torch, so that a worker process starts without them.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..batchsim import reset_many, step_many
from .envs import SosEnv

__all__ = ["BatchStep", "SosEnvBatch"]


@dataclass(frozen=True)
class BatchStep:
    """One step of a batch: per env (in order) the observation to hand on (of the new
    episode where one ended), the reward, done, and the info (DummyVecEnv's keys added);
    ``reset_infos``: the reset info of each env that was reset, by index."""

    observations: list[dict]
    rewards: list[float]
    dones: list[bool]
    infos: list[dict]
    reset_infos: dict[int, dict]


class SosEnvBatch:
    """A list of ``SosEnv`` (unwrapped) stepped and reset together, batched."""

    def __init__(self, envs: Sequence[object]) -> None:
        self.envs: list[SosEnv] = []
        for env in envs:
            if not isinstance(env, SosEnv):
                raise TypeError(
                    f"a batched vector env needs SosEnv instances, got {type(env).__name__} "
                    "(pass the env itself, not a gym.make wrapper)"
                )
            self.envs.append(env)

    def __len__(self) -> int:
        return len(self.envs)

    def reset(
        self,
        indices: Iterable[int],
        seeds: Sequence[int | None],
        options: Sequence[dict[str, Any] | None],
    ) -> dict[int, tuple[dict, dict]]:
        """Reset the envs ``indices`` (env k with ``seeds[k]``, ``options[k]``) in one
        simulator call: {k: (first observation, reset info)}."""
        which = list(indices)
        envs = self.envs
        for k in which:
            envs[k].prepare_reset(seed=seeds[k], options=options[k] or None)
        observations = reset_many([envs[k].current_sim for k in which])
        return {k: envs[k].finish_reset(obs) for k, obs in zip(which, observations, strict=True)}

    def step(self, actions: Sequence[Any] | np.ndarray) -> BatchStep:
        """Step every env with its action (``actions[k]``) in one simulator call, then reset
        those whose episode ended (DummyVecEnv's auto-reset)."""
        envs = self.envs
        for env in envs:
            env.prepare_step()
        results = step_many([env.current_sim for env in envs], actions)
        observations, rewards, dones, infos, finished = [], [], [], [], []
        for k, (env, result) in enumerate(zip(envs, results, strict=True)):
            obs, reward, terminated, truncated, info = env.finish_step(*result)
            done = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated
            if done:
                info["terminal_observation"] = obs
                finished.append(k)
            observations.append(obs)
            rewards.append(reward)
            dones.append(done)
            infos.append(info)
        none: list[Any] = [None] * len(envs)
        resets = self.reset(finished, none, none)
        reset_infos = {}
        for k, (obs, info) in resets.items():
            observations[k] = obs
            reset_infos[k] = info
        return BatchStep(observations, rewards, dones, infos, reset_infos)
