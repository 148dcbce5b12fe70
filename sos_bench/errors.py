"""One exception class per failure a user can cause.

The CLI prints ``str(error)`` (no traceback) and exits with status 2 for any ``SosBenchError``.
Messages say what was wrong, where (file, episode, field) and what to do.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class SosBenchError(Exception):
    """Base class of every error caused by user input."""


class SceneError(SosBenchError):
    """A scene argument or scene file cannot be used (missing, corrupt, wrong units, no floor)."""

    def __init__(self, source: str, problem: str) -> None:
        self.source = str(source)
        self.problem = problem
        super().__init__(self.source, problem)  # both args: picklable across processes

    def __str__(self) -> str:
        return f"{self.source}: {self.problem}"


class NoFreeSpaceError(SceneError):
    """A scene has no navigable cell after erosion."""


class SchemaError(SosBenchError):
    """An episode or results file does not match the schema (names the file and field)."""


class PolicyError(SosBenchError):
    """A policy plugin cannot be loaded or misbehaves (names the policy, episode and step)."""


class WeightsFileError(PolicyError):
    """A policy network file is missing, not a network file, or of another format version."""


class OutputError(SosBenchError, OSError):
    """An output that cannot be written as asked: a folder where a file is wanted, a path under a
    file, a read-only folder, a full disk (names the path and the reason), a video format whose
    encoder is missing. Also an OSError, so code that tolerates a failed write (the grid cache)
    still does."""


class DatasetError(SosBenchError):
    """An unknown dataset or split name, or a recipe that cannot be built."""


class ConditionError(SosBenchError):
    """An unknown visibility rule or noise model name, or a noise parameter out of range."""


def did_you_mean(name: str, choices: Iterable[object]) -> str:
    """A ' Did you mean X?' suffix for an unknown name, or '' when nothing is close."""
    close = difflib.get_close_matches(str(name), [str(c) for c in choices], n=1)
    return f" Did you mean {close[0]!r}?" if close else ""
