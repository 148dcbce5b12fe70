"""APPO: PPO whose learner runs one rollout behind collection, on the other core
(``sos-bench train --algorithm appo``).

Synchronous PPO (``FastPPO``) collects a rollout, then updates on it while the envs wait, so
an env step costs collection + update. ``APPO`` overlaps them: while the learner runs update k
on rollout k (in a thread of this process), rollout k+1 is collected by a copy of the policy
with the parameters from before update k (the *behaviour* policy). When both are done the
behaviour copy takes the learner's new parameters and the next pair starts. On two cores a
step then costs about max(collection, update) instead of their sum. The schedule, with
theta_k the learner's parameters before update k::

    collection:  rollout 0 (theta_0) | rollout 1 (theta_0) | rollout 2 (theta_1) | ...
    learner:                         | update 0 on rollout 0 | update 1 on rollout 1 | ...
                                       theta_0 -> theta_1      theta_1 -> theta_2

so update k starts from theta_k on data that theta_(k-1) collected: one update stale (none for
update 0). The last rollout is updated on before ``learn`` returns.

The loss is FastPPO's (SB3's PPO: the clipped surrogate, the value loss, advantage
normalisation per minibatch, gradient clipping, the same epochs, minibatches and
hyper-parameters; ``FastPPO._update``, the very code), with the ratio against the behaviour
policy's log-probabilities recorded at collection: the clipping bounds the step from the policy
that acted, as in APPO/IMPALA-style learners without V-trace. The advantages (GAE) and returns
are computed at the end of collection with the values the behaviour policy recorded, as SB3
does, not recomputed with the learner's current parameters: that costs nothing (a
recomputation is a forward pass over the rollout, about 8 % of an update), keeps the update
bit for bit FastPPO's when the data is fresh (update 0, and tests/test_appo.py), and the
learner's value network differs from the behaviour's by one update only.

Threads: the learner thread and collection each run torch on the process's ``torch_threads``
(1 by default: torch's ops run on the calling thread, so the two use one core each; torch
releases the GIL in its kernels). The envs' Python holds the GIL: ``--vec-env processes
--workers 1`` steps them in a worker process, so that this process holds the GIL only for the
forward pass and the bookkeeping (docs/training.md has the measurements).

State: ``policy`` (with its optimizer) is the learner's, the one saved, exported and resumed;
``behaviour`` is not saved. ``save`` first waits for a running update, so that a checkpoint is
never written from parameters mid-update (the callback's checkpoints fall during collection);
an update's logs are recorded when it is waited for, in the calling thread. A failed update
raises its error in the thread that waits for it. ``max_action_std`` caps the learner's
standard deviation between updates, before the behaviour copies it (what the training
callback does before every rollout for PPO). Checkpoints are PPO's zip files.
"""

from __future__ import annotations

import copy
import threading
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.buffers import DictRolloutBuffer
from stable_baselines3.common.utils import obs_as_tensor

from .fast_ppo import FastPPO

if TYPE_CHECKING:
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.vec_env import VecEnv

__all__ = ["APPO"]


class _Update:
    """One update of the learner, run in a thread (or at once: ``threaded`` False)."""

    def __init__(self, model: APPO, buffer: Any, progress: float, threaded: bool) -> None:
        self.model, self.buffer, self.progress = model, buffer, progress
        self.stats: dict[str, Any] | None = None
        self.error: BaseException | None = None
        self.thread: threading.Thread | None = None
        if threaded:
            self.thread = threading.Thread(target=self.run, name="appo-learner", daemon=True)
            self.thread.start()
        else:
            self.run()

    def run(self) -> None:
        try:
            self.stats = self.model._update(self.model.policy, self.buffer, self.progress)
        except BaseException as error:  # raised where the update is waited for
            self.error = error

    def wait(self) -> dict[str, Any]:
        if self.thread is not None:
            self.thread.join()
        if self.error is not None:
            raise self.error
        assert self.stats is not None
        return self.stats


class APPO(FastPPO):
    """PPO with the learner one rollout behind collection (module docstring).
    ``max_action_std``: the cap of the policy's standard deviation, applied between updates
    (None: none); not saved, as ``update_threads`` is not."""

    threaded = True
    """Run the updates in a thread (False: at once, in turn with collection; the same
    schedule and results, tests/test_appo.py)."""

    def __init__(self, *args: Any, max_action_std: float | None = None, **kwargs: Any) -> None:
        self.max_action_std = max_action_std
        self._running: _Update | None = None
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        self.behaviour: ActorCriticPolicy = copy.deepcopy(self.policy)
        self.behaviour.optimizer = None  # type: ignore[assignment]
        self.behaviour.set_training_mode(False)
        self._buffers = [self.rollout_buffer, copy.deepcopy(self.rollout_buffer)]
        self._running = None

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "behaviour",
            "_buffers",
            "_running",
            "max_action_std",
            "threaded",
        ]

    # -- the learner ----------------------------------------------------------------------
    def wait_for_update(self) -> None:
        """Wait for the running update, if any, and record its logs (or raise its error). A
        wait cut short (SIGTERM, Ctrl-C) leaves the update to be waited for by the next."""
        running = self._running
        if running is None:
            return
        if running.thread is not None:
            running.thread.join()
        self._running = None
        self._record(running.wait())

    def _start_update(self, buffer: Any) -> None:
        """Cap the learner's std, give the behaviour policy the learner's parameters, start
        the update on ``buffer`` (rollout k, collected by the behaviour's previous ones)."""
        if self._running is not None:
            raise RuntimeError("an update is already running")
        self._sync_behaviour()
        self._update_learning_rate(self.policy.optimizer)
        self._running = _Update(self, buffer, self._current_progress_remaining, self.threaded)

    def _sync_behaviour(self) -> None:
        if self.max_action_std is not None:
            from .train import cap_action_std

            cap_action_std(self, self.max_action_std)
        self.behaviour.load_state_dict(self.policy.state_dict())

    def train(self) -> None:
        """One update on ``rollout_buffer`` with nothing running beside it (FastPPO's)."""
        self.wait_for_update()
        super().train()

    def save(self, *args: Any, **kwargs: Any) -> None:
        self.wait_for_update()
        super().save(*args, **kwargs)

    # -- collection -----------------------------------------------------------------------
    def collect_rollouts(
        self, env: VecEnv, callback: BaseCallback, rollout_buffer: Any, n_rollout_steps: int
    ) -> bool:
        """SB3's ``OnPolicyAlgorithm.collect_rollouts`` (2.x) acting with ``behaviour``
        instead of ``policy``; the same steps, buffer and callback calls otherwise."""
        assert self._last_obs is not None, "No previous observation was provided"
        policy = self.behaviour
        policy.set_training_mode(False)
        n_steps = 0
        rollout_buffer.reset()
        if self.use_sde:
            policy.reset_noise(env.num_envs)
        callback.on_rollout_start()
        new_obs: Any = None
        dones: Any = None
        while n_steps < n_rollout_steps:
            if self.use_sde and self.sde_sample_freq > 0 and n_steps % self.sde_sample_freq == 0:
                policy.reset_noise(env.num_envs)
            with torch.no_grad():
                obs_tensor = obs_as_tensor(self._last_obs, self.device)
                actions, values, log_probs = policy(obs_tensor)
            actions = actions.cpu().numpy()
            clipped_actions = actions
            if isinstance(self.action_space, spaces.Box):
                if policy.squash_output:
                    clipped_actions = policy.unscale_action(clipped_actions)
                else:
                    clipped_actions = np.clip(
                        actions, self.action_space.low, self.action_space.high
                    )
            new_obs, rewards, dones, infos = env.step(clipped_actions)
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            n_steps += 1
            if isinstance(self.action_space, spaces.Discrete):
                actions = actions.reshape(-1, 1)
            for idx, done in enumerate(dones):
                if (
                    done
                    and infos[idx].get("terminal_observation") is not None
                    and infos[idx].get("TimeLimit.truncated", False)
                ):
                    terminal_obs = policy.obs_to_tensor(infos[idx]["terminal_observation"])[0]
                    with torch.no_grad():
                        terminal_value = policy.predict_values(terminal_obs)[0]
                    rewards[idx] += self.gamma * terminal_value
            rollout_buffer.add(
                self._last_obs,
                actions,
                rewards,
                self._last_episode_starts,
                values,
                log_probs,
            )
            self._last_obs = new_obs
            self._last_episode_starts = dones
        with torch.no_grad():
            values = policy.predict_values(obs_as_tensor(new_obs, self.device))
        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    def learn(
        self,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1,
        tb_log_name: str = "APPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> APPO:
        """SB3's ``OnPolicyAlgorithm.learn`` with update k beside rollout k+1 (module
        docstring); the last rollout is updated on before it returns."""
        iteration = 0
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        callback.on_training_start(locals(), globals())
        assert self.env is not None
        if not all(isinstance(b, DictRolloutBuffer) for b in self._buffers):
            raise TypeError("APPO trains on Dict observations (the MultiInputPolicy)")
        self._sync_behaviour()
        try:
            while self.num_timesteps < total_timesteps:
                buffer = self._buffers[iteration % 2]
                if not self.collect_rollouts(self.env, callback, buffer, self.n_steps):
                    break
                iteration += 1
                self._update_current_progress_remaining(self.num_timesteps, total_timesteps)
                self.wait_for_update()
                if log_interval is not None and iteration % log_interval == 0:
                    self.dump_logs(iteration)
                self._start_update(buffer)
        finally:
            # also after an error or a stop during collection: the update finishes (it is
            # short), so that the checkpoint written next holds a whole update
            self.wait_for_update()
        callback.on_training_end()
        return self
