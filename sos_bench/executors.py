"""Where the per-scene work of `generate` and `evaluate` runs: local processes or a Ray cluster.

Both commands shard their work by scene and give every shard exactly the same inputs whatever
runs it; the driver merges the shards' outputs in scene order. So the executor, like the number
of workers, never changes an output byte.

An executor has one operation, ``map_unordered(fn, args_list)``: call ``fn(*args)`` for every
tuple of ``args_list`` and yield ``(index, result)`` pairs as the calls finish (any order).
``fn`` must be a module-level function (it is pickled by reference) and its arguments and result
picklable. On an error (or KeyboardInterrupt) in a call, the calls not yet started are cancelled
and the error is raised in the driver, unwrapped (a SosBenchError keeps its one-line message).

``shares_filesystem`` says whether the calls see the driver's files: True for local processes,
so a shard may write its finished part itself (resume keeps every finished row); False for Ray,
where results always come back to the driver by value and the driver writes them (a cluster
needs a shared filesystem for the scene files only, never for outputs).

``run_resumable`` is the runner both commands use on top of an executor: the shards' finished
parts under ``<out>.parts/`` (keyed by the run, so a rerun resumes, a run of other arguments
is refused while parts of another run are there, and ``--restart`` discards them),
a lock on the output (``<out>.lock``), the progress bar, the merge into the output, cleanup.

Ray is an optional dependency (``pip install -e ".[ray]"``): this module imports it only
when a RayExecutor is made.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
import socket
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from types import ModuleType
from typing import Any, TypeVar

from .cache import CacheSettings
from .errors import SosBenchError
from .io_utils import OutputKind, atomic_write_bytes, atomic_write_text, check_output_path

T = TypeVar("T")
_ExecutorT = TypeVar("_ExecutorT", bound="Executor")

EXECUTORS = ("local", "ray")

RAY_INSTALL_HINT = (
    'pip install "ray[default]" in the environment that runs sos-bench (in a clone: '
    'pip install -e ".[ray]")'
)


class Executor:
    """Base class: ``map_unordered``, ``run`` (results in input order) and a context manager."""

    name = "executor"
    shares_filesystem = True

    def map_unordered(self, fn: Callable, args_list: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        raise NotImplementedError

    def run(self, fn: Callable, args_list: Sequence[tuple]) -> list:
        """``[fn(*args) for args in args_list]``, computed by this executor."""
        args_list = list(args_list)
        results: list = [None] * len(args_list)
        for index, result in self.map_unordered(fn, args_list):
            results[index] = result
        return results

    def close(self) -> None:
        """Release what the executor started (a no-op for local processes)."""

    def __enter__(self: _ExecutorT) -> _ExecutorT:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def describe(self) -> str:
        return self.name


class LocalExecutor(Executor):
    """Processes on this machine (``spawn`` start method: no state inherited from the driver).

    workers: the most processes at once (default: all cores); never more than there are calls.
    With one process (or one call) the calls run in the driver's own process, one after another.
    Workers die with the driver (``die_with_driver``).
    """

    name = "local"
    shares_filesystem = True

    def __init__(self, workers: int | None = None) -> None:
        if workers is not None and int(workers) < 1:
            raise ValueError(f"workers must be >= 1, got {workers!r}")
        self.workers = None if workers is None else int(workers)

    def pool_size(self, calls: int) -> int:
        return max(1, min(self.workers or os.cpu_count() or 1, calls or 1))

    def map_unordered(self, fn: Callable, args_list: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        args_list = list(args_list)
        if self.pool_size(len(args_list)) == 1:
            for index, args in enumerate(args_list):
                yield index, fn(*args)
            return
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(
            max_workers=self.pool_size(len(args_list)),
            mp_context=ctx,
            initializer=die_with_driver,
            initargs=(os.getpid(),),
        ) as pool:
            futures = {pool.submit(fn, *args): index for index, args in enumerate(args_list)}
            try:
                for future in as_completed(futures):
                    yield futures[future], future.result()
            except BaseException:  # an error, Ctrl-C or the consumer stopping: start no more
                for future in futures:
                    future.cancel()
                raise

    def describe(self) -> str:
        return f"local ({self.workers or os.cpu_count() or 1} worker(s))"


PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_driver(driver_pid: int) -> None:
    """Worker initializer: the worker ends when its driver dies, even by ``kill -9`` (it would
    otherwise go on computing and writing parts). Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``;
    elsewhere, or if that fails, a daemon thread that polls the parent pid each second."""
    import signal
    import sys
    import threading
    import time

    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0:
                if os.getppid() != driver_pid:  # the driver died before prctl took effect
                    os._exit(1)
                return
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while os.getppid() == driver_pid:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="sos-bench-driver-watch", daemon=True).start()


def import_ray() -> ModuleType:
    """The ``ray`` module, or a SosBenchError saying how to install it."""
    try:
        import ray
    except ImportError as err:
        raise SosBenchError(
            f"--executor ray needs Ray, which is not installed ({err}); install "
            f"it with: {RAY_INSTALL_HINT}"
        ) from None
    return ray


class RayExecutor(Executor):
    """Ray tasks (one CPU each): a local Ray runtime, or a running cluster.

    address: None starts a local runtime on this machine (unless one is already running in this
    process, or RAY_ADDRESS names a cluster); "auto" or "HOST:PORT" (or "ray://HOST:10001")
    connects to a cluster started with `ray start --head`. num_cpus: the CPUs of a local runtime
    (default: all cores); not allowed with an address (the cluster decides).
    The runtime is started on ``__enter__`` or the first ``map_unordered``, and shut down by
    ``close`` only when this executor started it. Tasks whose worker process dies are retried
    by Ray (3 times by default); an exception raised by ``fn`` is not retried.
    """

    name = "ray"
    shares_filesystem = False

    def __init__(
        self, address: str | None = None, num_cpus: int | None = None, *, log_to_driver: bool = True
    ) -> None:
        self._ray = import_ray()
        if address and num_cpus is not None:
            raise SosBenchError(
                "--workers (Ray's num_cpus) applies to a local Ray runtime only; "
                "a cluster (--ray-address) runs as many tasks as it has CPUs"
            )
        self.address = address or None
        self.num_cpus = None if num_cpus is None else int(num_cpus)
        self.log_to_driver = log_to_driver
        self._started = False

    def _ensure_runtime(self) -> ModuleType:
        ray = self._ray
        if not ray.is_initialized():
            kwargs: dict = {"include_dashboard": False, "log_to_driver": self.log_to_driver}
            if self.address:
                check_reachable(self.address)
                kwargs["address"] = self.address
            elif self.num_cpus is not None:
                kwargs["num_cpus"] = self.num_cpus
            try:
                ray.init(**kwargs)
            except (ConnectionError, ValueError, RuntimeError) as err:
                where = self.address or "a local Ray runtime"
                raise SosBenchError(f"cannot start or connect to {where}: {err}") from None
            self._started = True
        return ray

    def map_unordered(self, fn: Callable, args_list: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        args_list = list(args_list)
        if not args_list:
            return
        ray = self._ensure_runtime()
        remote = ray.remote(num_cpus=1)(_call)
        index_of = {remote.remote(fn, *args): index for index, args in enumerate(args_list)}
        pending = list(index_of)
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                for ref in ready:
                    try:
                        result = ray.get(ref)
                    except ray.exceptions.RayTaskError as err:
                        cause = getattr(err, "cause", None)
                        if isinstance(cause, BaseException):
                            raise cause from None
                        raise
                    yield index_of[ref], result
        except BaseException:
            for ref in pending:
                # already finished or gone: nothing to cancel
                with contextlib.suppress(Exception):
                    ray.cancel(ref)
            raise

    def __enter__(self) -> RayExecutor:
        self._ensure_runtime()  # connection errors before any work or progress bar
        return self

    def close(self) -> None:
        if self._started:
            self._ray.shutdown()
            self._started = False

    def describe(self) -> str:
        return f"ray ({self.address or 'local runtime'})"


def _call(fn: Callable[..., T], *args: Any) -> T:
    """The one Ray remote function: any picklable callable (builtins included) with its args."""
    return fn(*args)


def check_reachable(address: str, timeout: float = 5.0) -> None:
    """Fail fast on a HOST:PORT (or ray://HOST:PORT) nobody answers on: Ray itself retries for
    minutes. "auto" and other forms are left to Ray."""
    import re

    match = re.fullmatch(r"(?:ray://)?\[?([^\]/]+?)\]?:(\d+)", address.strip())
    if not match:
        return
    host, port = match.group(1), int(match.group(2))
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as err:
        raise SosBenchError(
            f"cannot reach the Ray cluster at {address} ({err}); is `ray start "
            "--head` running there and its port open? (docs/cluster.md)"
        ) from None


def make_executor(
    kind: str = "local", *, workers: int | None = None, ray_address: str | None = None
) -> Executor:
    """The executor the command-line options name (``--executor``, ``--workers``,
    ``--ray-address``). With Ray, ``workers`` is the local runtime's CPU count."""
    if kind not in EXECUTORS:
        raise SosBenchError(f"unknown executor {kind!r}; choose one of {', '.join(EXECUTORS)}")
    if kind == "local":
        if ray_address:
            raise SosBenchError("--ray-address needs --executor ray")
        return LocalExecutor(workers)
    return RayExecutor(address=ray_address, num_cpus=workers)


# --------------------------------------------------------------------------------------------
# The resumable, sharded runner of `generate` and `evaluate`

RUN_KEY_FILE = "run.json"


def resolve_executor(executor: Executor | None, workers: int | None) -> Executor:
    """``executor``, or ``LocalExecutor(workers)`` when none is given (not both)."""
    if executor is None:
        return LocalExecutor(workers)
    if workers is not None:
        raise ValueError("give workers or executor, not both")
    return executor


def resolve_cache(cache: CacheSettings | None) -> CacheSettings:
    """``cache``, or ``CacheSettings.from_env()`` of this process (the driver) when None: so
    every worker, local or on a cluster, uses the cache settings of the command's environment."""
    return cache if cache is not None else CacheSettings.from_env()


@dataclass(frozen=True)
class PartsFolder:
    """``<out>.parts/``: the finished parts of one run, named by the caller, and ``run.json``
    holding the key of that run. Picklable: local workers get it and write their parts."""

    path: Path
    run_key: str

    @classmethod
    def for_output(cls, out: Path, run_key: str) -> PartsFolder:
        out = Path(out)
        return cls(out.with_name(out.name + ".parts"), run_key)

    def part(self, name: str) -> Path:
        return self.path / name

    def finished_parts(self) -> list[Path]:
        """The parts in the folder: every file but ``run.json`` and the hidden temporary files
        of writes that never finished (``atomic_write_bytes``)."""
        if not self.path.is_dir():
            return []
        return sorted(
            p for p in self.path.iterdir() if p.name != RUN_KEY_FILE and not p.name.startswith(".")
        )

    def open(self, *, restart: bool = False) -> None:
        """Create the folder for this run.

        A folder of another run (``run.json`` holds another key) that holds no finished part
        (a run refused or crashed before its first part) is taken over; one with finished
        parts is refused, saying how to resume them or discard them. ``restart``: discard
        whatever the folder holds, this run's parts included, and start afresh.
        """
        key_file = self.path / RUN_KEY_FILE
        if restart and self.path.exists():
            shutil.rmtree(self.path)
        elif key_file.exists() and self._recorded_key(key_file) != self.run_key:
            finished = self.finished_parts()
            if finished:
                raise SosBenchError(
                    f"{self.path} holds {len(finished)} finished part(s) of a different run "
                    "(other arguments, episodes, seed, policy, its code or weights); rerun "
                    "with that run's arguments to resume it, pass --restart to discard its "
                    "parts, or choose another --out"
                )
            shutil.rmtree(self.path)  # nothing finished: nothing to keep
        self.path.mkdir(parents=True, exist_ok=True)
        atomic_write_text(key_file, json.dumps({"key": self.run_key}))

    @staticmethod
    def _recorded_key(key_file: Path) -> str | None:
        try:
            key = json.loads(key_file.read_text()).get("key")
        except (OSError, ValueError, AttributeError):
            return None
        return key if isinstance(key, str) else None

    def write(self, name: str, data: bytes) -> None:
        atomic_write_bytes(self.part(name), data)

    def foreign_part(self, name: str) -> SosBenchError:
        """The error for a part written by another run (its key is not this run's)."""
        return SosBenchError(
            f"{self.part(name)} was written by a different run (its key is "
            "not this run's); another run used the same --out? Delete "
            f"{self.path} and run again"
        )

    def remove(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)


@dataclass(frozen=True)
class Shard:
    """One call of a resumable run: ``compute(*args, emit)``, which calls ``emit(name, data)``
    once for each finished part (``parts`` of them: the progress bar's units)."""

    args: tuple
    parts: int = 1


def _shard_to_parts(compute: Callable, args: tuple, folder: PartsFolder) -> int:
    """A worker that sees the driver's files: each part is written as soon as it is done."""
    written = [0]

    def emit(name: str, data: bytes) -> None:
        folder.write(name, data)
        written[0] += 1

    compute(*args, emit)
    return written[0]


def _shard_by_value(compute: Callable, args: tuple) -> list[tuple[str, bytes]]:
    """A worker that may not see the driver's files (Ray): the parts, by value."""
    parts: list[tuple[str, bytes]] = []
    compute(*args, lambda name, data: parts.append((name, data)))
    return parts


def run_resumable(
    out: Path,
    run_key: str,
    plan: Callable[[PartsFolder], Sequence[Shard]],
    compute: Callable,
    merge: Callable[[PartsFolder], T],
    *,
    total: int,
    executor: Executor | None = None,
    workers: int | None = None,
    progress: bool = True,
    description: str = "",
    unit: str = "part",
    folder_output: bool = False,
    replaces: OutputKind | None = None,
    restart: bool = False,
) -> T:
    """Run sharded work into ``out``, resumably; returns what ``merge`` returns.

    The run holds ``<out>.lock`` (``RunLock``) throughout, and keeps its finished parts in
    ``<out>.parts/`` (``PartsFolder``; a folder of another run is refused when it holds a
    finished part, taken over when it holds none; ``restart``: its parts are discarded first,
    whoever wrote them). ``plan(folder)``
    gives the shards with work left (the caller skips the parts it finds done);
    ``compute(*shard.args, emit)``, a module-level function, computes one shard. With an
    executor that shares the driver's filesystem each worker writes its parts itself; otherwise
    they come back by value and the driver writes them. ``merge(folder)`` then writes the
    output (atomically) from the parts and the folder is removed. ``total``: the parts of the
    whole run (the progress bar's length). ``out`` is checked first (``check_output_path``;
    ``folder_output``: it is a folder; ``replaces``: the kind of existing file it may replace),
    so an output that cannot be written, or must not be, fails before any work.
    """
    from tqdm import tqdm

    executor = resolve_executor(executor, workers)
    out = Path(out)
    check_output_path(out, folder=folder_output, replaces=replaces)
    folder = PartsFolder.for_output(out, run_key)
    with RunLock(out):
        folder.open(restart=restart)
        shards = list(plan(folder))
        bar = tqdm(
            total=total,
            initial=total - sum(s.parts for s in shards),
            unit=unit,
            desc=description,
            disable=not progress,
        )
        try:
            if executor.shares_filesystem:
                for _, count in executor.map_unordered(
                    _shard_to_parts, [(compute, s.args, folder) for s in shards]
                ):
                    bar.update(count)
            else:
                for _, parts in executor.map_unordered(
                    _shard_by_value, [(compute, s.args) for s in shards]
                ):
                    for name, data in parts:
                        folder.write(name, data)
                    bar.update(len(parts))
        finally:
            bar.close()
        result = merge(folder)
        folder.remove()
    return result


# --------------------------------------------------------------------------------------------
# The run lock


class RunLockedError(SosBenchError):
    """Another live run writes the same output."""


@dataclass(frozen=True)
class LockHolder:
    pid: int
    host: str
    started: str
    """UTC, ISO 8601."""

    def describe(self) -> str:
        return f"pid {self.pid} on {self.host}, started {self.started}"


class RunLock:
    """``<out>.lock``: one run at a time on an output.

    The lock is an ``flock`` on the file, which holds the holder's pid, host and start time
    (JSON, for the message). The kernel drops the flock when its process dies, so a lock left by
    a dead process (``kill -9``) is taken over by the next run; a live holder makes the second
    run fail at once with a RunLockedError naming it. Released (and the file removed) on exit.
    """

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        self.path = self.out.with_name(self.out.name + ".lock")
        self._fd: int | None = None

    def acquire(self) -> None:
        """Take the lock, or raise RunLockedError at once when a live run holds it."""
        import fcntl  # POSIX only, like the rest of the runner's file handling

        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = self._read_holder(fd)
                os.close(fd)
                who = holder.describe() if holder else "another process"
                raise RunLockedError(
                    f"{self.out} is being written by another "
                    f"run ({who}); wait for it, or stop it, or choose another "
                    f"output (lock: {self.path})"
                ) from None
            except OSError:
                os.close(fd)
                raise
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:  # else the holder removed the file between our open and flock: retry
                break
            os.close(fd)
        holder = LockHolder(
            os.getpid(),
            socket.gethostname(),
            datetime.now(timezone.utc).isoformat(timespec="seconds"),
        )
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(dataclasses.asdict(holder)).encode(), 0)
        self._fd = fd

    @staticmethod
    def _read_holder(fd: int) -> LockHolder | None:
        try:
            data = json.loads(os.pread(fd, 4096, 0).decode())
            return LockHolder(int(data["pid"]), str(data["host"]), str(data["started"]))
        except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
            return None

    def release(self) -> None:
        if self._fd is None:
            return
        # unlinked while still locked: a waiting run then sees a new file
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> RunLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
