"""The conditions an episode runs under: the visibility rule, the depth noise and the actuation
noise, by name (``--visibility``, ``--depth-noise``, ``--actuation-noise``; the registries are
``visibility.VISIBILITY_RULES`` and ``noise.DEPTH_NOISE_MODELS`` / ``ACTUATION_NOISE_MODELS``).

The defaults (geometric, none, none) are the benchmark of the paper's table. A results file
records the conditions (``record``) only when they are not the defaults, so files of default
runs keep their bytes; results of different conditions never share a leaderboard table.
"""

from __future__ import annotations

from dataclasses import dataclass

from .noise import (
    ACTUATION_NOISE_MODELS,
    DEPTH_NOISE_MODELS,
    NONE,
    ActuationNoise,
    DepthNoise,
    actuation_noise_model,
    depth_noise_model,
)
from .visibility import GEOMETRIC, VISIBILITY_RULES, VisibilityRule, visibility_rule

__all__ = ["DEFAULT_CONDITIONS", "Conditions"]


@dataclass(frozen=True)
class Conditions:
    """Names of the visibility rule and the noise models (ConditionError for an unknown one)."""

    visibility: str = GEOMETRIC.name
    depth_noise: str = NONE
    actuation_noise: str = NONE

    def __post_init__(self) -> None:
        visibility_rule(self.visibility)
        depth_noise_model(self.depth_noise)
        actuation_noise_model(self.actuation_noise)

    @property
    def rule(self) -> VisibilityRule:
        return VISIBILITY_RULES[self.visibility]

    @property
    def depth(self) -> DepthNoise | None:
        return DEPTH_NOISE_MODELS[self.depth_noise]

    @property
    def actuation(self) -> ActuationNoise | None:
        return ACTUATION_NOISE_MODELS[self.actuation_noise]

    @property
    def is_default(self) -> bool:
        return self == DEFAULT_CONDITIONS

    @property
    def noisy(self) -> bool:
        return self.depth is not None or self.actuation is not None

    def to_dict(self) -> dict[str, str]:
        return {
            "visibility": self.visibility,
            "depth_noise": self.depth_noise,
            "actuation_noise": self.actuation_noise,
        }

    def record(self) -> dict[str, str] | None:
        """What a results file stores under ``conditions``: None (nothing) for the defaults."""
        return None if self.is_default else self.to_dict()

    @classmethod
    def from_record(cls, record: object) -> Conditions:
        """The conditions of a results file's ``conditions`` value (missing: the defaults)."""
        if record is None:
            return DEFAULT_CONDITIONS
        if not isinstance(record, dict):
            raise TypeError(f"conditions must be an object, got {type(record).__name__}")
        return cls(**{k: str(v) for k, v in record.items()})

    def label(self) -> str:
        """A short text, e.g. "visibility depth5x5, depth noise stereo, actuation noise none"."""
        return (
            f"visibility {self.visibility}, depth noise {self.depth_noise}, "
            f"actuation noise {self.actuation_noise}"
        )


DEFAULT_CONDITIONS = Conditions()
