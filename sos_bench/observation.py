"""The observation contract: what a policy gets each step (docs/spec.md section 11), declared once.

The simulator builds its observation dict from ``FIELDS`` (sos_bench.sim), the Gymnasium
environments build their observation space and their array form from it
(sos_bench.learn.envs), and tests/test_observation.py checks that the table of docs/spec.md
section 11 is ``spec_table()``.

The harness gives scalars (``target_angle``, ``step``) as Python numbers; the Gymnasium form
gives every value as an array, scalars as 1-element arrays (``array_form``), and
``harness_form`` turns it back into the plugin's view (``learn.envs.PolicyView`` applies it).

Tour episodes (several targets, docs/spec.md section 11) add ``TOUR_FIELDS``: one slot per
target up to ``K_MAX`` (``MAX_TOUR_TARGETS``, defined here and re-exported by
``episodes.tour_schema``, so that the simulator needs no pyarrow), padded with zeros and
masked; ``tour_slots`` computes them. The single-target keys then hold the unseen target nearest
in straight-line (floor-plane) distance (``nearest_unseen``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "FIELDS",
    "HARNESS_KEYS",
    "KEYS",
    "K_MAX",
    "MAX_TOUR_TARGETS",
    "TARGET_NORMAL",
    "TOUR_FIELDS",
    "TOUR_KEYS",
    "ObservationField",
    "array_form",
    "body_frame_normal",
    "body_frame_vector",
    "harness_form",
    "nearest_unseen",
    "spec_table",
    "tour_slots",
    "tour_spec_table",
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


MAX_TOUR_TARGETS = 5
"""K_max: the observation's target slots; a tour episode with more targets is refused
(episodes.tour_schema re-exports it)."""
K_MAX = MAX_TOUR_TARGETS
"""Target slots of a tour observation (K_max)."""

TOUR_FIELDS = (
    ObservationField(
        "targets_vector",
        "float64",
        (K_MAX, 2),
        -math.inf,
        math.inf,
        "each target's floor position in the body frame (x forward, y left), metres; slot k is "
        "target k of the episode, rows past K are 0",
    ),
    ObservationField(
        "targets_angle",
        "float64",
        (K_MAX,),
        -math.pi,
        math.pi,
        "atan2 of each row of `targets_vector`, in [-pi, pi); 0 past K",
    ),
    ObservationField(
        "targets_normal",
        "float64",
        (K_MAX, 3),
        -1.0,
        1.0,
        "each target's n_T in the body frame as `target_normal`; 0, 0, 0 for a point target and "
        "past K",
    ),
    ObservationField(
        "targets_seen",
        "int8",
        (K_MAX,),
        0,
        1,
        "1 once the target has been seen (its visibility test passed at a settle), else 0",
    ),
    ObservationField(
        "targets_mask", "int8", (K_MAX,), 0, 1, "1 for the K slots that hold a target, 0 past K"
    ),
)
"""The slots of a tour episode's observation, after ``HARNESS_KEYS`` (tour episodes only)."""
TOUR_KEYS = tuple(field.key for field in TOUR_FIELDS)


def body_frame_vector(target_xy: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """float64 [2]: the world floor point ``target_xy`` ([2] or [3]) in the body frame of
    ``pose`` (x, y, yaw): x forward, y left."""
    dx, dy = float(target_xy[0] - pose[0]), float(target_xy[1] - pose[1])
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array([c * dx + s * dy, -s * dx + c * dy])


def body_frame_angle(vector: np.ndarray) -> float:
    """atan2 of a body-frame vector [2], in [-pi, pi)."""
    angle = math.atan2(vector[1], vector[0])
    return -math.pi if angle >= math.pi else angle


def nearest_unseen(position_xy: np.ndarray, targets: np.ndarray, seen: np.ndarray) -> int:
    """The index of the unseen target (targets [K, 3], seen bool [K]) nearest to the floor
    point ``position_xy`` in straight-line floor-plane distance, ties to the smaller index;
    among all targets when every one is seen. 0 for a single target."""
    if len(targets) == 1:
        return 0
    d = np.hypot(targets[:, 0] - position_xy[0], targets[:, 1] - position_xy[1])
    candidates = ~seen if not seen.all() else np.ones_like(seen)
    return int(np.argmin(np.where(candidates, d, np.inf)))  # argmin: the first of equal ones


def tour_slots(
    pose: np.ndarray, targets: np.ndarray, normals: np.ndarray, seen: np.ndarray
) -> dict:
    """The ``TOUR_FIELDS`` of a robot at ``pose`` (x, y, yaw) for targets [K, 3] (world),
    normals [K, 3] (world; zero rows for point targets) and seen bool [K], K <= K_MAX: slot k
    is target k, computed as the single-target keys are (``body_frame_vector``, bit for bit),
    rows k >= K zero."""
    count = len(targets)
    if not 1 <= count <= K_MAX:
        raise ValueError(f"a tour observation holds 1 to {K_MAX} targets, got {count}")
    vectors = np.zeros((K_MAX, 2))
    angles = np.zeros(K_MAX)
    frame_normals = np.zeros((K_MAX, 3))
    for k in range(count):
        vectors[k] = body_frame_vector(targets[k], pose)
        angles[k] = body_frame_angle(vectors[k])
        frame_normals[k] = body_frame_normal(normals[k], float(pose[2]))
    flags = np.zeros(K_MAX, dtype=np.int8)
    flags[:count] = np.asarray(seen, dtype=bool)
    mask = np.zeros(K_MAX, dtype=np.int8)
    mask[:count] = 1
    values = (vectors, angles, frame_normals, flags, mask)
    return dict(zip(TOUR_KEYS, values, strict=True))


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


def tour_spec_table() -> str:
    """The markdown table of the tour slots in docs/spec.md section 11 (K_max written out)."""
    rows = ["| key | type | meaning |", "|---|---|---|"]
    rows += [
        f"| `{f.key}` | {f.doc_type().replace(str(K_MAX), 'K_max', 1)} | {f.meaning} |"
        for f in TOUR_FIELDS
    ]
    return "\n".join(rows) + "\n"
