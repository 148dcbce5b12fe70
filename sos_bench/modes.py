"""The collision modes and the outcomes of an episode: str-valued enums whose members read,
print, hash and serialise as their values ("cs", "success"), so files written with them are the
files written with plain strings. The rules they name are in ``sos_bench.sim``; this module
imports nothing, so that the command line can offer the modes as choices without loading the
simulator.
"""

from __future__ import annotations

from enum import Enum

__all__ = ["Mode", "Outcome"]


class _ValueEnum(str, Enum):
    """A str-valued enum that reads, prints, hashes and serialises as its value: ``json.dumps``,
    f-strings and dict keys see "cs", not "Mode.CS" (on every Python version)."""

    def __str__(self) -> str:
        return self.value

    def __format__(self, format_spec: str) -> str:
        return format(self.value, format_spec)

    def __hash__(self) -> int:
        return hash(self.value)


class Mode(_ValueEnum):
    """How a forward move that meets a blocked cell is handled (``sos_bench.sim``), in the
    order of the paper's Table I."""

    CS = "cs"
    """Collisions with sliding along the wall (habitat-sim try_step)."""
    CNS = "cns"
    """Collisions without sliding: stop at the contact point."""
    NCNS = "ncns"
    """No collisions: a collision ends the episode as a failure."""

    @property
    def label(self) -> str:
        """The column label of the paper's Table I: C&S, C&NS, NC&NS."""
        return _MODE_LABELS[self]

    @classmethod
    def values(cls) -> tuple[str, ...]:
        """("cs", "cns", "ncns"): the plain strings (command-line choices, results keys)."""
        return tuple(m.value for m in cls)

    @classmethod
    def parse(cls, value: object) -> Mode:
        if isinstance(value, cls):
            return value
        try:
            return cls(str(value).lower())
        except ValueError:
            raise ValueError(
                f"unknown collision mode {value!r}; use one of {', '.join(cls.values())}"
            ) from None


_MODE_LABELS = {Mode.CS: "C&S", Mode.CNS: "C&NS", Mode.NCNS: "NC&NS"}


class Outcome(_ValueEnum):
    """How an episode ended (``sos_bench.sim``)."""

    SUCCESS = "success"
    """The target became observable."""
    COLLISION = "collision"
    """A collision in mode ncns."""
    TIMEOUT = "timeout"
    """max_steps steps without success."""
