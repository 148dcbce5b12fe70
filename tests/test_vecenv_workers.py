"""SosProcessVecEnv's workers: the VecEnv API across processes, and what a failing, dead or
hung worker gives (one line naming it, never a hang); close() leaves no shared memory behind.
(The bits of its steps against DummyVecEnv: tests/test_vecenv.py.)"""

from __future__ import annotations

import gc
import os
import signal
import time
from multiprocessing import shared_memory

import numpy as np
import pytest

from sos_bench.datasets import load_recipe
from sos_bench.learn.envs import SosEnv
from sos_bench.learn.vecenv import SosProcessVecEnv, SosVecEnv, VecEnvWorkerError

TEST_SPLIT = str(load_recipe("sos-procedural-v1").split("test").committed_path)


def _factories(n: int, bad: int | None = None, how: str = "raise"):
    """n small inspection envs; env ``bad`` raises (or hangs) in its step."""

    def make(k):
        def thunk():
            env = SosEnv(TEST_SPLIT, depth_resolution=(8, 8), max_steps=12)
            if k == bad:
                if how == "start-up":
                    raise FileNotFoundError("no such episodes file: broken.parquet")

                def finish_step(*args):
                    if how == "hang":
                        time.sleep(120)
                    raise ValueError("the env broke\non two lines")

                env.finish_step = finish_step
            return env

        return thunk

    return [make(k) for k in range(n)]


class _Segment:
    """A shared-memory block by name: ``exists()`` attaches to it (portable: no /dev/shm)."""

    def __init__(self, name: str) -> None:
        self.name = name

    def exists(self) -> bool:
        try:
            block = shared_memory.SharedMemory(name=self.name)
        except FileNotFoundError:
            return False
        block.close()
        return True


def _segment(venv: SosProcessVecEnv) -> _Segment:
    assert venv._shm is not None
    return _Segment(venv._shm.name)


def _actions(n: int) -> np.ndarray:
    return np.tile(np.array([[0.0, 0.5, 0.0]], np.float32), (n, 1))


def test_the_vec_env_api_reaches_each_env_in_its_worker():
    n = 5
    venv = SosProcessVecEnv(_factories(n), workers=2)
    local = SosVecEnv(_factories(n))
    try:
        assert venv.shares == [(0, 2), (2, 5)]
        assert venv.get_attr("max_steps") == [12] * n
        venv.set_attr("max_steps", 7, indices=[1, 3])
        assert venv.get_attr("max_steps") == [12, 7, 12, 7, 12]
        assert venv.get_attr("max_steps", indices=[4, 0, 3]) == [12, 12, 7]
        assert venv.get_attr("max_steps", indices=-1) == [12]
        assert venv.env_method("get_wrapper_attr", "max_steps", indices=[3, 0]) == [7, 12]
        # a method with keywords, whose results come back in the order of the indices asked
        got = venv.env_method("reset", seed=3, indices=[4, 0])
        want = local.env_method("reset", seed=3, indices=[4, 0])
        assert [info for _, info in got] == [info for _, info in want]
        assert got[0][0]["depth"].tobytes() == want[0][0]["depth"].tobytes()
        assert venv.env_is_wrapped(SosEnv) == [False] * n
        # an attribute error is the env's (SB3's has_attr relies on it), not a broken worker
        with pytest.raises(AttributeError, match="no_such_attribute"):
            venv.get_attr("no_such_attribute")
        assert not venv.has_attr("no_such_attribute") and venv.has_attr("max_steps")
        with pytest.raises(IndexError, match="out of range"):
            venv.get_attr("max_steps", indices=[5])
        venv.seed(0)
        venv.reset()
        # a value that cannot cross (the simulator holds an Embree scene): the env goes on
        with pytest.raises(TypeError, match="reply does not pickle"):
            venv.get_attr("current_sim", indices=[0])
        # bad actions: one line, and the env goes on
        with pytest.raises(ValueError, match=r"shape \(5, 3\)"):
            venv.step(np.zeros((4, 3)))
        bad = _actions(n).astype(np.float64)
        bad[2, 1] = np.nan
        with pytest.raises(ValueError, match=r"envs \[2\] hold a non-finite"):
            venv.step(bad)
        _, rewards, dones, infos = venv.step(_actions(n))
        assert rewards.dtype == np.float32 and dones.dtype == bool and len(infos) == n
        venv.step_async(_actions(n))
        venv.reset()  # the pending step's replies are read first, not taken for the reset's
        assert len(venv.step(_actions(n))[3]) == n
        # the step's timings, one clock across the processes: sent, each share, all received
        times = venv.last_step_times
        assert times is not None and len(times.workers) == 2
        for began, ended, cpu in times.workers:
            assert times.sent <= began <= ended <= times.received and cpu >= 0
        # without the selector (Windows' pipes): multiprocessing's wait, the same replies
        selector, venv._selector = venv._selector, None
        try:
            assert venv.get_attr("max_steps") == [12, 7, 12, 7, 12]
            assert len(venv.step(_actions(n))[3]) == n
        finally:
            venv._selector = selector
        # a reply nobody asked for (calls and replies out of step): one line, not a spin
        venv._send(1, ("get_attr", "max_steps", [0]), "a stray call")
        assert venv._conns[1].poll(30)
        with pytest.raises(VecEnvWorkerError, match=r"worker 1 of 2 .* answered out of turn"):
            venv.get_attr("max_steps", indices=[0])
        segment = _segment(venv)
        assert segment.exists()
    finally:
        venv.close()
        local.close()
    assert not segment.exists()
    assert not any(p.is_alive() for p in venv.processes)
    venv.close()  # twice: nothing


@pytest.mark.parametrize("how", ["raise", "kill"])
def test_a_failing_or_dead_worker_is_one_line_naming_it_never_a_hang(how):
    n = 4
    venv = SosProcessVecEnv(_factories(n, bad=3 if how == "raise" else None), workers=2)
    segment = _segment(venv)
    try:
        venv.seed(0)
        venv.reset()
        if how == "kill":
            os.kill(venv.processes[1].pid, signal.SIGKILL)
            venv.processes[1].join(10)
        pid = venv.processes[1].pid
        t0 = time.perf_counter()
        with pytest.raises(VecEnvWorkerError) as caught:
            venv.step(_actions(n))
        assert time.perf_counter() - t0 < 30
        message = str(caught.value)
        assert "\n" not in message
        assert f"worker 1 of 2 (envs 2-3, pid {pid})" in message and "during step" in message
        if how == "raise":
            assert "failed: ValueError: the env broke on two lines (at " in message
        else:
            assert "died (killed by SIGKILL)" in message
        # unusable afterwards, and says why
        with pytest.raises(VecEnvWorkerError, match=r"worker 1 of 2.*close"):
            venv.reset()
    finally:
        venv.close()
    assert not segment.exists()
    assert not any(p.is_alive() for p in venv.processes)


def test_a_worker_that_hangs_is_reported_after_the_timeout():
    venv = SosProcessVecEnv(_factories(2, bad=0, how="hang"), workers=2)
    venv.timeout = 2.0  # (the start-up has the default: 600 s)
    segment = _segment(venv)
    try:
        venv.seed(0)
        venv.reset()
        t0 = time.perf_counter()
        with pytest.raises(VecEnvWorkerError, match=r"worker 0 of 2 .* within 2 s during step"):
            venv.step(_actions(2))
        assert time.perf_counter() - t0 < 10
    finally:
        t0 = time.perf_counter()
        venv.close()
        assert time.perf_counter() - t0 < 10  # the hung worker is killed, not waited for
    assert not segment.exists()
    assert not any(p.is_alive() for p in venv.processes)


def test_a_failing_factory_fails_the_start_up_and_leaves_nothing_running(monkeypatch):
    created, started = [], []

    class Recording(shared_memory.SharedMemory):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            created.append(self.name)

    real_init = SosProcessVecEnv.__init__

    def recording_init(self, *args, **kwargs):
        started.append(self)
        real_init(self, *args, **kwargs)

    monkeypatch.setattr(shared_memory, "SharedMemory", Recording)
    monkeypatch.setattr(SosProcessVecEnv, "__init__", recording_init)
    with pytest.raises(VecEnvWorkerError) as caught:
        SosProcessVecEnv(_factories(3, bad=2, how="start-up"), workers=2)
    message = str(caught.value)
    assert "worker 1 of 2 (envs 1-2" in message and "during start-up" in message
    assert "failed: FileNotFoundError: no such episodes file: broken.parquet" in message
    assert not any(_Segment(name).exists() for name in created)
    assert len(started[0].processes) == 2
    assert not any(p.is_alive() for p in started[0].processes)
    for bad in (0, 4, 1.5):
        with pytest.raises(ValueError, match="workers must be an int from 1 to"):
            SosProcessVecEnv(_factories(3), workers=bad)  # type: ignore[arg-type]


def test_a_vec_env_dropped_without_close_unlinks_its_memory():
    venv = SosProcessVecEnv(_factories(2), workers=1)
    segment, process = _segment(venv), venv.processes[0]
    assert segment.exists()
    del venv
    gc.collect()
    assert not segment.exists()
    process.join(10)
    assert not process.is_alive()
