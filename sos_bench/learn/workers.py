"""The worker side of ``vecenv.SosProcessVecEnv``: shared-memory buffers and the worker's loop.

One block of shared memory (``multiprocessing.shared_memory``, created and unlinked by the
main process) holds, for every env of the vector env, its observation (one array per key of the
Dict space, the space's dtype), the last observation of an episode that ended
(``terminal_observation``), its action (float64, what the simulator reads) and its reward
(float32) and done flag (DummyVecEnv's buffers' dtypes). ``BufferLayout`` places them; both
sides map the same layout as numpy arrays.

A worker owns a contiguous share of the envs (``lo``..) and steps them together in one
simulator call (``envbatch.SosEnvBatch``). Per step the pipe carries a one-word command one way
and the share's infos (small dicts: the terminal observation stays in shared memory, the info
names its keys) and its timings (``vecenv.StepTimes``) the other way; no observation array is
pickled. Every reply is ``("ok", value)``, ``("error", one line)`` (step, reset: fatal) or
``("raise", exception)`` (an attribute or method call that raised).

This module imports neither stable-baselines3 nor torch: a worker starts without them.
"""

from __future__ import annotations

import contextlib
import pickle
import signal
import threading
import time
import traceback
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from multiprocessing import shared_memory
from multiprocessing.connection import Connection
from typing import Any, cast

import numpy as np

__all__ = ["BufferLayout", "TerminalInShm", "one_line", "worker_main"]

_ALIGN = 64


@dataclass(frozen=True)
class BufferLayout:
    """Where each array lies in the shared block: (name, offset, shape, dtype) and the size.
    Names: ``obs/KEY``, ``term/KEY``, ``actions``, ``rewards``, ``dones``."""

    entries: tuple[tuple[str, int, tuple[int, ...], str], ...]
    size: int

    @classmethod
    def build(
        cls,
        num_envs: int,
        keys: Sequence[str],
        shapes: dict[str, tuple[int, ...]],
        dtypes: dict[str, np.dtype],
        action_shape: tuple[int, ...],
    ) -> BufferLayout:
        wanted: list[tuple[str, tuple[int, ...], np.dtype]] = []
        for key in keys:
            wanted.append((f"obs/{key}", (num_envs, *shapes[key]), np.dtype(dtypes[key])))
        for key in keys:
            wanted.append((f"term/{key}", (num_envs, *shapes[key]), np.dtype(dtypes[key])))
        wanted.append(("actions", (num_envs, *action_shape), np.dtype(np.float64)))
        wanted.append(("rewards", (num_envs,), np.dtype(np.float32)))
        wanted.append(("dones", (num_envs,), np.dtype(np.bool_)))
        entries, offset = [], 0
        for name, shape, dtype in wanted:
            entries.append((name, offset, shape, dtype.str))
            nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
            offset += -(-nbytes // _ALIGN) * _ALIGN
        return cls(tuple(entries), max(offset, _ALIGN))

    def views(self, buf: memoryview) -> dict[str, np.ndarray]:
        """The arrays over ``buf`` (a SharedMemory's ``buf``), by name."""
        return {
            name: np.ndarray(shape, dtype=np.dtype(dtype), buffer=buf, offset=offset)
            for name, offset, shape, dtype in self.entries
        }


@dataclass(frozen=True)
class TerminalInShm:
    """Stands in an info's ``terminal_observation`` on the pipe: the observation's keys in
    order (their arrays in the ``term/KEY`` buffers), any value that does not fit its buffer
    (not an array of the space's dtype and shape: none for SosEnv) as it is, and whether it
    was an OrderedDict."""

    keys: tuple[str, ...]
    extra: dict[str, Any] = field(default_factory=dict)
    ordered: bool = False

    def restore(self, views: dict[str, np.ndarray], index: int) -> dict:
        items = [
            (key, self.extra[key] if key in self.extra else views[f"term/{key}"][index].copy())
            for key in self.keys
        ]
        return OrderedDict(items) if self.ordered else dict(items)


def one_line(error: BaseException) -> str:
    """``Type: message (at file:line)`` on one line: the innermost frame of the traceback."""
    text = " ".join(f"{type(error).__name__}: {error}".split())
    frames = traceback.extract_tb(error.__traceback__)
    if frames:
        last = frames[-1]
        text += f" (at {last.filename.rsplit('/', 1)[-1]}:{last.lineno})"
    return text


def worker_main(conn: Connection, payload: bytes, index: int) -> None:
    """A worker process: build the envs of ``payload`` (cloudpickled factories), send the
    spaces, map the shared block it is told of, then serve commands until ``close`` or the
    main process goes (its end of the pipe closed)."""
    # Ctrl-C reaches the whole process group: the main process decides (and closes us)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        from tqdm import tqdm

        # tqdm's default lock is a named semaphore (in /dev/shm) that a killed worker would
        # leave to the resource tracker; a worker's bars need no lock across processes
        tqdm.set_lock(threading.RLock())
    except ImportError:
        pass
    try:
        _serve(conn, payload)
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        pass
    finally:
        conn.close()


def _serve(conn: Connection, payload: bytes) -> None:
    import cloudpickle  # type: ignore[import-untyped]

    from .envbatch import SosEnvBatch

    try:
        batch = SosEnvBatch([make() for make in cloudpickle.loads(payload)])
        first = batch.envs[0]
        keys = list(cast("Any", first.observation_space).spaces)
        conn.send(("ok", (first.observation_space, first.action_space)))
    except Exception as error:
        conn.send(("error", one_line(error)))
        return
    message = conn.recv()
    if message[0] != "attach":  # close: the start-up failed in the main process
        return
    _, name, layout, lo = message
    shm = shared_memory.SharedMemory(name=name)
    try:
        views = layout.views(cast("memoryview", shm.buf))
        conn.send(("ok", None))
        _loop(conn, batch, keys, views, lo)
    finally:
        views = {}
        with contextlib.suppress(BufferError):  # views held by a traceback: exit unmaps
            shm.close()


def _loop(
    conn: Connection, batch: Any, keys: list[str], views: dict[str, np.ndarray], lo: int
) -> None:
    n = len(batch)
    obs_bufs = [(key, views[f"obs/{key}"]) for key in keys]
    actions, rewards, dones = views["actions"], views["rewards"], views["dones"]

    def store(k: int, obs: dict) -> None:
        for key, buf in obs_bufs:
            buf[lo + k] = obs[key]  # the cast DummyVecEnv's _save_obs makes

    while True:
        message = conn.recv()
        command = message[0]
        if command == "close":
            conn.send(("ok", None))
            return
        try:
            if command == "step":
                began, cpu = time.perf_counter(), time.thread_time()
                step = batch.step(actions[lo : lo + n].copy())
                for k, info in enumerate(step.infos):
                    store(k, step.observations[k])
                    rewards[lo + k] = step.rewards[k]
                    dones[lo + k] = step.dones[k]
                    if "terminal_observation" in info:
                        info["terminal_observation"] = _to_shm(
                            info["terminal_observation"], views, lo + k
                        )
                times = (began, time.perf_counter(), time.thread_time() - cpu)
                reply: tuple = ("ok", (step.infos, step.reset_infos, times))
            elif command == "reset":
                _, seeds, options = message
                resets = batch.reset(range(n), seeds, options)
                for k, (obs, _) in resets.items():
                    store(k, obs)
                reply = ("ok", {k: info for k, (_, info) in resets.items()})
            else:
                reply = ("ok", _env_call(batch.envs, message))
        except Exception as error:
            reply = _failure(command, error)
        try:  # pickled whole before a byte is written
            if command == "step" and reply[0] == "ok":  # plain data: no ForkingPickler
                conn.send_bytes(pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL))
            else:
                conn.send(reply)
        except (EOFError, BrokenPipeError):
            raise
        except Exception as error:  # a value that does not pickle (an attribute's)
            conn.send(_failure(command, TypeError(f"the reply does not pickle: {error}")))


def _env_call(envs: list, message: tuple) -> Any:
    """get_attr / set_attr / env_method on the envs ``local`` of the share."""
    command = message[0]
    if command == "get_attr":
        _, attr, local = message
        return [getattr(envs[k], attr) for k in local]
    if command == "set_attr":
        _, attr, value, local = message
        for k in local:
            setattr(envs[k], attr, value)
        return None
    if command == "env_method":
        _, method, args, kwargs, local = message
        return [getattr(envs[k], method)(*args, **kwargs) for k in local]
    raise ValueError(f"unknown command {command!r}")


def _failure(command: str, error: Exception) -> tuple:
    """The reply for an error: ``("error", line)`` for step and reset (the share's state is
    lost: fatal), ``("raise", error)`` for an attribute or method call, which the main process
    raises as it is (an AttributeError stays one: ``has_attr`` relies on it), the line when the
    error does not pickle."""
    if command not in ("step", "reset"):
        try:
            pickle.dumps(error)
        except Exception:
            pass
        else:
            return ("raise", error)
    return ("error", one_line(error))


def _to_shm(obs: Any, views: dict[str, np.ndarray], index: int) -> Any:
    """Write a terminal observation into the ``term/`` buffers; what goes on the pipe."""
    if not isinstance(obs, dict):
        return obs
    extra = {}
    for key, value in obs.items():
        buf = views.get(f"term/{key}")
        if (
            buf is not None
            and isinstance(value, np.ndarray)
            and value.dtype == buf.dtype
            and value.shape == buf.shape[1:]
        ):
            buf[index] = value
        else:
            extra[key] = value
    return TerminalInShm(tuple(obs), extra, isinstance(obs, OrderedDict))
