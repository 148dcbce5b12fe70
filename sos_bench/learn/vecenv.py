"""A stable-baselines3 VecEnv that steps all its environments in one batched simulator call.

``SosVecEnv`` is DummyVecEnv's contract (same observations, rewards, dones and infos, the
same auto-reset with ``terminal_observation``, the same seeding) over ``SosEnv`` instances in
this process, but each step renders every env's depth image and tests every env's visibility
in one call per scene (sos_bench.batchsim) instead of one per env. tests/test_vecenv.py checks
it against DummyVecEnv over the same envs, bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from copy import deepcopy
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from ..batchsim import reset_many, step_many
from .envs import SosEnv

__all__ = ["SosVecEnv"]


class SosVecEnv(DummyVecEnv):
    """DummyVecEnv over SosEnv factories (each returns a new, unwrapped ``SosEnv``), batched."""

    def __init__(self, env_fns: Sequence[Callable[[], SosEnv]]) -> None:
        super().__init__(list(env_fns))
        self.sos_envs: list[SosEnv] = []
        """``envs`` (the same objects), typed as the SosEnv instances they are."""
        for env in self.envs:
            if not isinstance(env, SosEnv):
                raise TypeError(
                    f"SosVecEnv needs SosEnv instances, got {type(env).__name__} "
                    "(pass the env itself, not a gym.make wrapper)"
                )
            self.sos_envs.append(env)

    def reset(self) -> VecEnvObs:
        self._reset_envs(range(self.num_envs), self._seeds, self._options)
        self._reset_seeds()
        self._reset_options()
        return self._obs_from_buf()

    def step_wait(self) -> VecEnvStepReturn:
        envs = self.sos_envs
        for env in envs:
            env.prepare_step()
        results = step_many([env.current_sim for env in envs], self.actions)
        finished = []
        for k, (env, result) in enumerate(zip(envs, results, strict=True)):
            obs, self.buf_rews[k], terminated, truncated, self.buf_infos[k] = env.finish_step(
                *result
            )
            self.buf_dones[k] = terminated or truncated
            self.buf_infos[k]["TimeLimit.truncated"] = truncated and not terminated
            if self.buf_dones[k]:
                self.buf_infos[k]["terminal_observation"] = obs
                finished.append(k)
            else:
                self._save_obs(k, obs)
        none: list[Any] = [None] * self.num_envs
        self._reset_envs(finished, none, none)
        return (
            self._obs_from_buf(),
            np.copy(self.buf_rews),
            np.copy(self.buf_dones),
            deepcopy(self.buf_infos),
        )

    def _reset_envs(
        self,
        indices: Iterable[int],
        seeds: Sequence[int | None],
        options: Sequence[dict[str, Any] | None],
    ) -> None:
        which = list(indices)
        envs = self.sos_envs
        for k in which:
            envs[k].prepare_reset(seed=seeds[k], options=options[k] or None)
        observations = reset_many([envs[k].current_sim for k in which])
        for k, obs in zip(which, observations, strict=True):
            obs, self.reset_infos[k] = envs[k].finish_reset(obs)
            self._save_obs(k, obs)
