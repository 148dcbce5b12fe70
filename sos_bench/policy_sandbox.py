"""The harness's guard around a policy's code: every call of a plugin's reset(), act() or
act_batch() under a time limit (``call_with_timeout``; SIGALRM), whatever it raises or a
sys.exit turned into one PolicyError line naming the policy, the episode and the call
(``plugin_failure``), and a privileged policy given private copies of the simulator's grid and
episode (``plugin_grid``, ``plugin_episode``), so that nothing it writes reaches the run.
The protocol and the loading of policies are in ``sos_bench.policies``."""

from __future__ import annotations

import dataclasses
import signal
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, ParamSpec, TypeVar

from .errors import PolicyError

if TYPE_CHECKING:
    from .context import SceneContext
    from .episodes import Episode
    from .grid import Grid


class StepTimeout(Exception):
    """A policy call ran past its time limit (raised by ``call_with_timeout``'s alarm)."""


def plugin_failure(
    where: str, call: str, err: BaseException, timeout: float | None = None
) -> PolicyError:
    """The one-line error for a policy call that raised, called sys.exit or timed out."""
    if isinstance(err, StepTimeout):
        return PolicyError(f"{where}: {call} did not return within {timeout} s (--step-timeout)")
    if isinstance(err, SystemExit):
        return PolicyError(
            f"{where}: {call} called sys.exit({err.code!r}); a policy must not end the process"
        )
    return PolicyError(f"{where}: {call} raised {type(err).__name__}: {err}")


_Params = ParamSpec("_Params")
_Result = TypeVar("_Result")


def call_with_timeout(
    timeout: float | None,
    fn: Callable[_Params, _Result],
    *args: _Params.args,
    **kwargs: _Params.kwargs,
) -> _Result:
    """``fn(*args, **kwargs)``, interrupted after ``timeout`` seconds (SIGALRM; in the main
    thread only: elsewhere, where signals cannot be used, without a limit)."""
    if not timeout or threading.current_thread() is not threading.main_thread():
        return fn(*args, **kwargs)

    def on_alarm(signum: int, frame: object) -> None:
        raise StepTimeout

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        return fn(*args, **kwargs)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def plugin_grid(context: SceneContext) -> Grid:
    """The Grid a privileged policy sees: private copies of the simulator's arrays, so that
    nothing a policy writes (even after ``setflags(write=True)``) reaches the simulator."""
    return dataclasses.replace(context.grid)


def plugin_episode(episode: Episode) -> Episode:
    """The Episode record a privileged policy sees: a copy with private arrays (as above)."""
    return dataclasses.replace(episode)
