"""Stable-baselines3 VecEnvs that step their SosEnv instances in one batched simulator call.

``SosVecEnv`` is DummyVecEnv's contract (same observations, rewards, dones and infos, the
same auto-reset with ``terminal_observation``, the same seeding) over ``SosEnv`` instances in
this process, but each step renders every env's depth image and tests every env's visibility
in one call per scene (sos_bench.batchsim) instead of one per env.

``SosProcessVecEnv`` is the same contract over worker processes (sos_bench.learn.workers):
each worker owns a contiguous share of the envs and steps it in one batched simulator call
(envbatch.SosEnvBatch, the code SosVecEnv steps with); observations, actions, rewards and
dones lie in shared memory, and the pipe to each worker carries a command one way and the
share's infos the other (the step command pickled once; the main process waits on one
selector of every pipe and worker sentinel, registered once, and takes each share's rows and
infos as its reply comes, while the slower shares still step). A worker that fails or dies
makes the call raise VecEnvWorkerError naming it, never hang. tests/test_vecenv.py checks
both against DummyVecEnv, bit for bit.
"""

from __future__ import annotations

import contextlib
import itertools
import multiprocessing as mp
import pickle
import selectors
import signal
import sys
import time
import weakref
from collections import OrderedDict
from collections.abc import Callable, Iterable, Sequence
from copy import deepcopy
from dataclasses import dataclass
from multiprocessing import shared_memory
from multiprocessing.connection import Connection, wait
from typing import Any, cast

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from ..errors import SosBenchError
from .envbatch import SosEnvBatch
from .envs import SosEnv
from .workers import BufferLayout, TerminalInShm, worker_main

__all__ = ["SosProcessVecEnv", "SosVecEnv", "StepTimes", "VecEnvWorkerError"]


class SosVecEnv(DummyVecEnv):
    """DummyVecEnv over SosEnv factories (each returns a new, unwrapped ``SosEnv``), batched."""

    def __init__(self, env_fns: Sequence[Callable[[], SosEnv]]) -> None:
        super().__init__(list(env_fns))
        self.batch = SosEnvBatch(self.envs)
        self.sos_envs: list[SosEnv] = self.batch.envs
        """``envs`` (the same objects), typed as the SosEnv instances they are."""

    def reset(self) -> VecEnvObs:
        self._reset_envs(range(self.num_envs), self._seeds, self._options)
        self._reset_seeds()
        self._reset_options()
        return self._obs_from_buf()

    def step_wait(self) -> VecEnvStepReturn:
        step = self.batch.step(self.actions)
        for k, obs in enumerate(step.observations):
            self.buf_rews[k], self.buf_dones[k] = step.rewards[k], step.dones[k]
            self.buf_infos[k] = step.infos[k]
            self._save_obs(k, obs)
        for k, info in step.reset_infos.items():
            self.reset_infos[k] = info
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
        for k, (obs, info) in self.batch.reset(indices, seeds, options).items():
            self.reset_infos[k] = info
            self._save_obs(k, obs)


@dataclass(frozen=True)
class StepTimes:
    """When the last vector step's parts happened (``time.perf_counter()``, one clock for
    every process on Linux): the main process sent the step (``sent``), each worker began and
    ended its share (``workers``: (began, ended, CPU seconds between) per worker, from its
    command's arrival to its reply's pickling), the main process had every reply
    (``received``). benchmarks/bench_vecenv reads them: the workers' waits for the slowest
    share, the round trip's cost beyond it."""

    sent: float
    workers: tuple[tuple[float, float, float], ...]
    received: float


class VecEnvWorkerError(SosBenchError):
    """A worker process of a SosProcessVecEnv failed (its env raised) or died; names the
    worker, its envs and the error. The vector env is unusable afterwards (close() it)."""


_STEP = pickle.dumps(("step",), protocol=pickle.HIGHEST_PROTOCOL)
"""The step command, pickled once (what ``Connection.send(("step",))`` writes)."""


def default_start_method() -> str:
    """``forkserver`` where the platform has it, else ``spawn``: never ``fork``, which copies
    the threads' locks of torch (OpenMP) and Embree (TBB) into the child mid-use."""
    return "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"


def _shares(num_envs: int, workers: int) -> list[tuple[int, int]]:
    """Contiguous (lo, hi) shares of the envs, sizes differing by one at most."""
    bounds = [num_envs * w // workers for w in range(workers + 1)]
    return list(itertools.pairwise(bounds))


def _watch(conns: list[Connection], processes: list) -> selectors.BaseSelector | None:
    """One selector over every worker's pipe (data: (worker, True)) and process sentinel
    ((worker, False)); None where a pipe cannot be selected (Windows' pipes)."""
    if sys.platform == "win32":
        return None
    selector = selectors.DefaultSelector()
    try:
        for w, (conn, process) in enumerate(zip(conns, processes, strict=True)):
            selector.register(conn, selectors.EVENT_READ, (w, True))
            selector.register(process.sentinel, selectors.EVENT_READ, (w, False))
    except (OSError, ValueError):
        selector.close()
        return None
    return selector


def _release(shm: shared_memory.SharedMemory | None, processes: list) -> None:
    """The last resort (close() not called, or failed): end the workers, unlink the block."""
    for process in processes:
        if process.is_alive():
            process.kill()
            process.join(5)
    if shm is not None:
        with contextlib.suppress(FileNotFoundError):
            shm.unlink()


class SosProcessVecEnv(VecEnv):
    """SosVecEnv's contract over ``workers`` processes, each stepping its share of the envs
    in one batched simulator call, with the buffers in shared memory.

    ``env_fns``: factories each returning a new, unwrapped ``SosEnv`` (cloudpickled to the
    workers: closures are fine). Worker w owns envs ``shares[w]`` (contiguous, as equal as can
    be). ``start_method``: ``forkserver`` by default (``spawn`` where there is none).
    ``timeout``: seconds a call may wait for a worker's answer (None: no limit); a worker that
    dies is seen at once, whatever the timeout.
    """

    def __init__(
        self,
        env_fns: Sequence[Callable[[], SosEnv]],
        workers: int = 2,
        *,
        start_method: str | None = None,
        timeout: float | None = 600.0,
    ) -> None:
        env_fns = list(env_fns)
        if not env_fns:
            raise ValueError("SosProcessVecEnv needs at least one env factory")
        if not isinstance(workers, int) or not 1 <= workers <= len(env_fns):
            raise ValueError(
                f"workers must be an int from 1 to the number of envs ({len(env_fns)}), "
                f"got {workers!r}"
            )
        import cloudpickle  # type: ignore[import-untyped]

        self.shares = _shares(len(env_fns), workers)
        self.timeout = timeout
        self.start_method = start_method or default_start_method()
        self._conns: list[Connection] = []
        self.processes: list[Any] = []
        """The worker processes (multiprocessing.Process), in share order."""
        self._shm: shared_memory.SharedMemory | None = None
        self._views: dict[str, np.ndarray] = {}
        self._broken: str | None = None
        self._closed = False
        self._waiting = False
        self._selector: selectors.BaseSelector | None = None
        self._sent_at = 0.0
        self.last_step_times: StepTimes | None = None
        """The last step's timings (the benchmark's: the workers' busy time and waits)."""
        self._finalizer = weakref.finalize(self, _release, None, self.processes)
        t0 = time.perf_counter()
        try:
            ctx: Any = mp.get_context(self.start_method)
            for w, (lo, hi) in enumerate(self.shares):
                parent, child = ctx.Pipe(duplex=True)
                process = ctx.Process(
                    target=worker_main,
                    args=(child, cloudpickle.dumps(env_fns[lo:hi]), w),
                    name=f"sos-vecenv-worker-{w}",
                    daemon=True,
                )
                process.start()
                child.close()
                self._conns.append(parent)
                self.processes.append(process)
            self._selector = _watch(self._conns, self.processes)
            spaces_by_worker = self._collect("start-up", range(workers))
            observation_space, action_space = spaces_by_worker[0]
            if not isinstance(observation_space, spaces.Dict):
                raise TypeError("SosProcessVecEnv needs envs with a Dict observation space")
            self._keys = list(observation_space.spaces)
            shapes = {k: tuple(observation_space[k].shape or ()) for k in self._keys}
            dtypes = {k: np.dtype(observation_space[k].dtype) for k in self._keys}
            self._action_shape = tuple(action_space.shape or ())
            layout = BufferLayout.build(
                len(env_fns), self._keys, shapes, dtypes, self._action_shape
            )
            self._shm = shared_memory.SharedMemory(create=True, size=layout.size)
            self._finalizer.detach()
            self._finalizer = weakref.finalize(self, _release, self._shm, self.processes)
            self._views = layout.views(cast("memoryview", self._shm.buf))
            for w, (lo, _) in enumerate(self.shares):
                self._send(w, ("attach", self._shm.name, layout, lo), "start-up")
            self._collect("start-up", range(workers))
        except BaseException:
            self.close()
            raise
        self.startup_s = time.perf_counter() - t0
        """Seconds the constructor took: processes started, envs built, buffers mapped."""
        super().__init__(len(env_fns), observation_space, action_space)

    # -- talking to the workers -------------------------------------------------------------
    def _where(self, w: int) -> str:
        lo, hi = self.shares[w]
        pid = self.processes[w].pid
        return f"worker {w} of {len(self.shares)} (envs {lo}-{hi - 1}, pid {pid})"

    def _fail(self, w: int, what: str, problem: str) -> VecEnvWorkerError:
        self._broken = f"SosProcessVecEnv {self._where(w)} {problem} during {what}"
        return VecEnvWorkerError(self._broken)

    def _usable(self) -> None:
        if self._closed:
            raise RuntimeError("this SosProcessVecEnv is closed")
        if self._broken is not None:
            raise VecEnvWorkerError(f"{self._broken}; close() this vector env")

    def _died(self, w: int) -> str:
        process = self.processes[w]
        process.join(1)
        code = process.exitcode
        if code is None:
            return "closed its pipe"
        if code < 0:
            try:
                return f"died (killed by {signal.Signals(-code).name})"
            except ValueError:
                return f"died (signal {-code})"
        return f"died (exit status {code})"

    def _send(self, w: int, message: tuple | bytes, what: str) -> None:
        """``message`` to worker w: a tuple, pickled; bytes, already pickled (the step's)."""
        try:
            if isinstance(message, bytes):
                self._conns[w].send_bytes(message)
            else:
                self._conns[w].send(message)
        except (BrokenPipeError, ConnectionResetError, EOFError):
            raise self._fail(w, what, self._died(w)) from None

    def _collect(
        self, what: str, workers: Iterable[int], take: Callable[[int, Any], None] | None = None
    ) -> dict[int, Any]:
        """Each worker's reply (its values after "ok"), waiting on its pipe and on its process
        at once: a dead worker or one past the timeout raises VecEnvWorkerError. ``take(w,
        values)``: called with each "ok" reply as it comes."""
        waiting = list(workers)
        replies: dict[int, Any] = {}
        raised: BaseException | None = None
        deadline = None if self.timeout is None else time.monotonic() + self.timeout
        while waiting:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            answered, gone = self._ready(waiting, left)
            if not answered and not gone:
                raise self._fail(waiting[0], what, f"did not answer within {self.timeout:g} s")
            for w in gone - set(waiting):  # answered, then died: its sentinel would not wait
                raise self._fail(w, what, self._died(w))
            for w in list(waiting):
                conn = self._conns[w]
                if w in answered or (w in gone and conn.poll()):
                    try:
                        reply = conn.recv()
                    except (EOFError, ConnectionResetError):
                        raise self._fail(w, what, self._died(w)) from None
                    waiting.remove(w)
                    if reply[0] == "error":
                        raise self._fail(w, what, f"failed: {reply[1]}")
                    if reply[0] == "raise":
                        raised = raised or reply[1]
                    elif take is not None:
                        take(w, reply[1])
                    replies[w] = reply[1]
                elif w in gone:
                    raise self._fail(w, what, self._died(w))
        if raised is not None:
            raise raised
        return replies

    def _ready(self, waiting: list[int], timeout: float | None) -> tuple[set[int], set[int]]:
        """(workers of ``waiting`` whose pipe has a reply, workers whose process ended) once
        there is either, or two empty sets after ``timeout`` seconds. One poll over the
        selector of every pipe and sentinel, registered once (multiprocessing's ``wait``
        builds a new selector of the 2N handles per call); ``wait`` where there is none."""
        if self._selector is None:
            handles: list[Any] = [self._conns[w] for w in waiting]
            handles += [self.processes[w].sentinel for w in waiting]
            ready = wait(handles, timeout)
            return (
                {w for w in waiting if self._conns[w] in ready},
                {w for w in waiting if self.processes[w].sentinel in ready},
            )
        answered, gone = set(), set()
        for key, _ in self._selector.select(timeout):
            w, is_pipe = key.data
            if not is_pipe:
                gone.add(w)
            elif w in waiting:
                answered.add(w)
            else:  # a reply nobody asked for: the calls and replies are out of step
                self._broken = f"SosProcessVecEnv {self._where(w)} answered out of turn"
                raise VecEnvWorkerError(self._broken)
        return answered, gone

    def _call(self, what: str, messages: dict[int, tuple]) -> dict[int, Any]:
        self._usable()
        for w, message in messages.items():
            self._send(w, message, what)
        return self._collect(what, messages)

    def _by_worker(self, indices: VecEnvIndices) -> list[tuple[int, int, int]]:
        """(global index, worker, local index) of each of ``indices``, in their order."""
        if indices is None:
            which = list(range(self.num_envs))
        elif isinstance(indices, int):
            which = [indices]
        else:
            which = list(indices)
        out = []
        for i in which:
            if not -self.num_envs <= i < self.num_envs:
                raise IndexError(f"env index {i} out of range for {self.num_envs} envs")
            i %= self.num_envs
            w = next(w for w, (lo, hi) in enumerate(self.shares) if lo <= i < hi)
            out.append((i, w, i - self.shares[w][0]))
        return out

    def _per_env(self, what: str, indices: VecEnvIndices, message: Callable) -> list[Any]:
        """A call on the envs ``indices`` (grouped by worker); the results in their order."""
        where = self._by_worker(indices)
        local: dict[int, list[int]] = {}
        for _, w, k in where:
            local.setdefault(w, []).append(k)
        replies = self._call(what, {w: message(ks) for w, ks in local.items()})
        position = {w: 0 for w in local}
        out = []
        for _, w, _ in where:
            out.append(replies[w][position[w]] if replies[w] is not None else None)
            position[w] += 1
        return out

    # -- the VecEnv API ---------------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        if self._waiting:  # a step_async() not waited for: its replies first
            self.step_wait()
        replies = self._call(
            "reset",
            {
                w: ("reset", self._seeds[lo:hi], self._options[lo:hi])
                for w, (lo, hi) in enumerate(self.shares)
            },
        )
        for w, (lo, _) in enumerate(self.shares):
            for k, info in replies[w].items():
                self.reset_infos[lo + k] = info
        self._reset_seeds()
        self._reset_options()
        return self._observations()

    def step_async(self, actions: np.ndarray) -> None:
        self._usable()
        try:
            values = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError) as error:
            raise ValueError(f"actions are not an array of numbers ({error})") from None
        want = (self.num_envs, *self._action_shape)
        if values.shape != want:
            raise ValueError(f"actions must have shape {want} (one per env), got {values.shape}")
        if not np.isfinite(values).all():
            bad = sorted({int(i) for i in np.argwhere(~np.isfinite(values))[:, 0]})
            raise ValueError(f"actions of envs {bad} hold a non-finite value")
        np.copyto(self._views["actions"], values)
        self._sent_at = time.perf_counter()
        for w in range(len(self.shares)):
            self._send(w, _STEP, "step")
        self._waiting = True

    def step_wait(self) -> VecEnvStepReturn:
        if not self._waiting:
            raise RuntimeError("step_wait() without step_async()")
        self._waiting = False
        self._usable()
        views, shares = self._views, self.shares
        observations = OrderedDict((key, np.empty_like(views[f"obs/{key}"])) for key in self._keys)
        rewards, dones = np.empty_like(views["rewards"]), np.empty_like(views["dones"])
        infos: list[list[dict]] = [[] for _ in shares]
        times: list[Any] = [None] * len(shares)
        received = 0.0

        def take(w: int, value: tuple) -> None:
            # each share as its reply comes, while the slower shares are still stepping
            nonlocal received
            received = time.perf_counter()
            share_infos, reset_infos, times[w] = value
            lo, hi = shares[w]
            for key, out in observations.items():
                out[lo:hi] = views[f"obs/{key}"][lo:hi]
            rewards[lo:hi], dones[lo:hi] = views["rewards"][lo:hi], views["dones"][lo:hi]
            for k, info in enumerate(share_infos):
                terminal = info.get("terminal_observation")
                if isinstance(terminal, TerminalInShm):
                    info["terminal_observation"] = terminal.restore(views, lo + k)
            for k, info in reset_infos.items():
                self.reset_infos[lo + k] = info
            infos[w] = share_infos

        self._collect("step", range(len(shares)), take)
        self.last_step_times = StepTimes(self._sent_at, tuple(times), received)
        return observations, rewards, dones, [info for share in infos for info in share]

    def _observations(self) -> VecEnvObs:
        return OrderedDict((key, self._views[f"obs/{key}"].copy()) for key in self._keys)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._per_env("get_attr", indices, lambda ks: ("get_attr", attr_name, ks))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._per_env("set_attr", indices, lambda ks: ("set_attr", attr_name, value, ks))

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        return self._per_env(
            f"env_method {method_name!r}",
            indices,
            lambda ks: ("env_method", method_name, method_args, method_kwargs, ks),
        )

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        # the workers hold bare SosEnv instances (SosEnvBatch refuses anything else)
        return [False for _ in self._by_worker(indices)]

    def close(self) -> None:
        """End the workers (asked first, killed if they do not go) and unlink the shared
        memory. Safe to call twice, and after a worker failed."""
        if self._closed:
            return
        self._closed = True
        graceful = self._broken is None  # else a worker may hang: kill them all at once
        for w, conn in enumerate(self._conns):
            if graceful and self.processes[w].is_alive():
                with contextlib.suppress(OSError):
                    conn.send(("close",))
        for process in self.processes:
            if graceful:
                process.join(5)
            if process.is_alive():
                process.kill()
                process.join(5)
        if self._selector is not None:
            self._selector.close()
        for conn in self._conns:
            conn.close()
        self._views = {}
        self._finalizer()  # kills what is left, unlinks the block
        if self._shm is not None:
            # BufferError: a view still held somewhere; the mapping goes with the process
            with contextlib.suppress(BufferError):
                self._shm.close()
