"""What the tests of resumable runs share: a toy run of ``executors.run_resumable`` over six
numbers (one part per number, its square) and a plugin that fails at its N-th reset."""

from __future__ import annotations

from pathlib import Path

from sos_bench.executors import LocalExecutor, Shard, run_resumable


def square_parts(numbers, emit):
    """A shard: one part per number, its square."""
    for n in numbers:
        emit(f"{n:03d}.txt", str(n * n).encode())


def toy_run(out, key="k1", *, numbers=range(6), executor=None, compute=square_parts, restart=False):
    """Run the toy into ``out`` (the sum of the squares); returns (result, the numbers the plan
    found still to do)."""
    numbers = list(numbers)
    seen = {}

    def plan(folder):
        todo = [n for n in numbers if not folder.part(f"{n:03d}.txt").exists()]
        seen["todo"] = todo
        return [
            Shard((todo[i : i + 2],), parts=len(todo[i : i + 2])) for i in range(0, len(todo), 2)
        ]

    def merge(folder):
        total = sum(int(folder.part(f"{n:03d}.txt").read_text()) for n in numbers)
        Path(out).write_text(str(total))
        return total

    result = run_resumable(
        out,
        key,
        plan,
        compute,
        merge,
        total=len(numbers),
        executor=executor or LocalExecutor(1),
        progress=False,
        restart=restart,
    )
    return result, seen["todo"]


FAILS_AT = """
import os

class P:
    def reset(self, *, seed):
        self.resets = getattr(self, "resets", 0) + 1
        if str(self.resets) == os.environ.get("SOS_TEST_FAIL_AT"):
            raise RuntimeError("interrupted")
    def act(self, obs):
        return [1.0, 0.0, 1.0]
"""
"""A plugin (class P) whose reset raises at the $SOS_TEST_FAIL_AT-th call: an interrupted run."""
