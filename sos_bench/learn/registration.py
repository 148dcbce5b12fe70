"""The Gymnasium ids of the environments, registered without importing the environments
(nor torch): ``learn.envs`` registers them on import, and so does ``import sos_bench`` when
gymnasium is already imported, so that ``gym.make("sos_bench:sos/Inspection-v1", ...)`` works
in a fresh interpreter (Gymnasium imports the module named before the colon)."""

from __future__ import annotations

ENV_TASKS = {"sos/Inspection-v1": "inspection", "sos/PointNav-v1": "pointnav"}
"""Gymnasium id -> the environment's task (``SosEnv(task=...)``)."""


def register_envs() -> None:
    """Register every id of ``ENV_TASKS`` with Gymnasium (once; later calls do nothing)."""
    import gymnasium as gym

    for env_id, task in ENV_TASKS.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="sos_bench.learn.envs:SosEnv", kwargs={"task": task})
