"""The observation contract: what a policy gets each step (docs/spec.md section 11), declared once.

The simulator builds its observation dict from ``FIELDS`` (sos_bench.sim), the Gymnasium
environments build their observation space and their array form from it
(sos_bench.learn.envs), and tests/test_observation.py checks that the table of docs/spec.md
section 11 is ``spec_table()``.

The harness gives scalars (``target_angle``, ``step``) as Python numbers; the Gymnasium form
gives every value as an array, scalars as 1-element arrays (``array_form``), and
``harness_form`` turns it back into the plugin's view (``learn.envs.PolicyView`` applies it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "FIELDS",
    "HARNESS_KEYS",
    "KEYS",
    "TARGET_NORMAL",
    "ObservationField",
    "array_form",
    "body_frame_normal",
    "harness_form",
    "spec_table",
]


@dataclass(frozen=True)
class ObservationField:
    """One entry of the observation dict. ``shape``: () for a scalar, "H" and "W" stand for
    the depth resolution; ``low`` / ``high``: the bounds of the value (a number, a row that
    repeats over the shape, or "max_depth" / "max_steps", resolved per environment)."""

    key: str
    dtype: str
    shape: tuple[int | str, ...]
    low: float | str | tuple[float, ...]
    high: float | str | tuple[float, ...]
    meaning: str

    @property
    def scalar(self) -> bool:
        return self.shape == ()

    def doc_type(self) -> str:
        """The type as docs/spec.md writes it: "float32 [H, W]", "float", "int"."""
        if self.scalar:
            return "int" if self.dtype.startswith("int") else "float"
        return f"{self.dtype} [{', '.join(str(n) for n in self.shape)}]"

    def array_shape(self, depth_resolution: tuple[int, int]) -> tuple[int, ...]:
        """The shape of the value in the array form (a scalar as (1,))."""
        sizes = {"H": int(depth_resolution[0]), "W": int(depth_resolution[1])}
        if not self.shape:
            return (1,)
        return tuple(sizes[n] if isinstance(n, str) else n for n in self.shape)

    def bounds(
        self, depth_resolution: tuple[int, int], max_depth: float, max_steps: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) arrays of the array form's shape."""
        named = {"max_depth": float(max_depth), "max_steps": float(max_steps)}
        shape = self.array_shape(depth_resolution)
        low = named[self.low] if isinstance(self.low, str) else self.low
        high = named[self.high] if isinstance(self.high, str) else self.high
        return (
            np.broadcast_to(np.asarray(low, dtype=self.dtype), shape).copy(),
            np.broadcast_to(np.asarray(high, dtype=self.dtype), shape).copy(),
        )


FIELDS = (
    ObservationField(
        "depth",
        "float32",
        ("H", "W"),
        0.0,
        "max_depth",
        "z-depth image (section 5) at the policy's `depth_resolution` (default 128 x 128), metres",
    ),
    ObservationField(
        "target_vector",
        "float64",
        (2,),
        -math.inf,
        math.inf,
        "T's floor position in the body frame (x forward, y left), metres",
    ),
    ObservationField(
        "target_angle", "float64", (), -math.pi, math.pi, "atan2 of `target_vector`, in [-pi, pi)"
    ),
    ObservationField(
        "prev_actions",
        "float64",
        (3, 3),
        (0.0, 0.0, -1.0),
        1.0,
        "the last three clipped actions, newest first, zeros at the start",
    ),
    ObservationField("step", "int64", (), 0, "max_steps", "steps taken so far in the episode"),
)
KEYS = tuple(field.key for field in FIELDS)

TARGET_NORMAL = ObservationField(
    "target_normal",
    "float64",
    (3,),
    -1.0,
    1.0,
    "n_T of a surface target in the body frame (x forward, y left, z up); 0, 0, 0 for a point "
    "target (section 16)",
)
"""The surface targets' entry: in every observation the harness gives a policy, after ``KEYS``;
not in ``FIELDS``, so the Gymnasium space that the shipped networks were trained on keeps its
keys (the environments add it with ``target_normal=True``)."""
HARNESS_KEYS = (*KEYS, TARGET_NORMAL.key)
"""The keys of the observation the harness gives a policy (EpisodeSim.observation)."""


def body_frame_normal(normal: np.ndarray, yaw: float) -> np.ndarray:
    """float64 [3]: a world vector (n_T) in the body frame of a robot with heading ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array(
        [c * normal[0] + s * normal[1], -s * normal[0] + c * normal[1], float(normal[2])]
    )


def gym_fields(target_normal: bool = False) -> tuple[ObservationField, ...]:
    """The fields of the Gymnasium form: ``FIELDS``, and ``TARGET_NORMAL`` when asked."""
    return (*FIELDS, TARGET_NORMAL) if target_normal else FIELDS


def array_form(obs: dict, target_normal: bool = False) -> dict:
    """The observation with its scalars as 1-element arrays (the Gymnasium space's form)."""
    return {
        f.key: np.array([obs[f.key]], dtype=f.dtype) if f.scalar else obs[f.key]
        for f in gym_fields(target_normal)
    }


def harness_form(obs: dict) -> dict:
    """The inverse of ``array_form``: the observation as the harness gives it to a plugin, its
    scalars as Python numbers (``target_angle`` a float, ``step`` an int); other keys (e.g. the
    egocentric memory of a memory network's environment) unchanged. A plugin's ``act`` runs on
    this view in ``evaluate`` and on a Gymnasium environment alike (``learn.envs.PolicyView``)."""
    scalars = {f.key: f for f in (*FIELDS, TARGET_NORMAL) if f.scalar}
    out = {}
    for key, value in obs.items():
        field = scalars.get(key)
        if field is None:
            out[key] = value
        else:
            number = np.asarray(value).reshape(-1)[0]
            out[key] = int(number) if field.dtype.startswith("int") else float(number)
    return out


def spec_table() -> str:
    """The markdown table of docs/spec.md section 11."""
    rows = ["| key | type | meaning |", "|---|---|---|"]
    rows += [f"| `{f.key}` | {f.doc_type()} | {f.meaning} |" for f in (*FIELDS, TARGET_NORMAL)]
    return "\n".join(rows) + "\n"
