"""Frames: our world is z-up; habitat's is y-up with the agent looking along -z.

A point maps by ``(x, y, z) -> (x, z, -y)`` (``z_up_to_habitat``; a proper rotation, the inverse
of the y-up mesh conversion of docs/spec.md). A heading yaw (counter-clockwise from +x, seen from
above) is the rotation by ``a = yaw - pi/2`` about habitat's +y, stored as the quaternion
``[0, sin(a/2), 0, cos(a/2)]`` (x, y, z, w), as habitat-lab's own generator writes them: it turns
habitat's forward (0, 0, -1) into (-sin a, 0, -cos a) = (cos yaw, 0, -sin yaw), the image of our
heading (cos yaw, sin yaw, 0). Both angles grow with a left turn.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["HABITAT_FORWARD", "HABITAT_UP", "z_up_to_habitat", "habitat_to_z_up",
           "yaw_to_habitat_rotation", "rotate_vector", "habitat_rotation_to_yaw"]

HABITAT_FORWARD = (0.0, 0.0, -1.0)
"""The agent's forward axis in habitat's frame."""
HABITAT_UP = (0.0, 1.0, 0.0)


def z_up_to_habitat(xyz) -> np.ndarray:
    """Our world (x, y, z), z up -> habitat (x, z, -y), y up. Works on [..., 3]."""
    p = np.asarray(xyz, dtype=np.float64)
    return np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)


def habitat_to_z_up(xyz) -> np.ndarray:
    """Habitat (x, y, z), y up -> our world (x, -z, y), z up. Works on [..., 3]."""
    p = np.asarray(xyz, dtype=np.float64)
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


def yaw_to_habitat_rotation(yaw: float) -> list[float]:
    """Quaternion [x, y, z, w] of the habitat agent facing our heading ``yaw``.

    The rotation by a = yaw - pi/2 (taken in [0, 2 pi)) about habitat's +y axis.
    """
    a = (float(yaw) - math.pi / 2.0) % (2.0 * math.pi)
    return [0.0, math.sin(a / 2.0), 0.0, math.cos(a / 2.0)]


def rotate_vector(quaternion_xyzw, vector) -> np.ndarray:
    """The vector [3] rotated by the unit quaternion [x, y, z, w] (normalised first)."""
    q = np.asarray(quaternion_xyzw, dtype=np.float64).reshape(4)
    norm = float(np.linalg.norm(q))
    if not np.isfinite(norm) or norm < 1e-12:
        raise ValueError(f"not a rotation quaternion: {q.tolist()}")
    q = q / norm
    u, w = q[:3], q[3]
    v = np.asarray(vector, dtype=np.float64).reshape(3)
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def habitat_rotation_to_yaw(quaternion_xyzw) -> float:
    """Our yaw in [0, 2 pi) of a habitat agent rotation [x, y, z, w] (its forward's heading)."""
    fx, _, fz = rotate_vector(quaternion_xyzw, HABITAT_FORWARD)
    if math.hypot(fx, fz) < 1e-9:
        raise ValueError("the rotation points the agent straight up or down: no heading")
    yaw = math.atan2(-fz, fx) % (2.0 * math.pi)
    return 0.0 if yaw >= 2.0 * math.pi else yaw
