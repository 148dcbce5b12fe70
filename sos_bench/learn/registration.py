"""The Gymnasium ids of the environments, registered without importing the environments
(nor torch): ``learn.envs`` registers them on import, and so does ``import sos_bench`` when
gymnasium is already imported, so that ``gym.make("sos_bench:sos/Inspection-v1", ...)`` works
in a fresh interpreter (Gymnasium imports the module named before the colon). The names of
the training tasks and of the vector envs training steps them in are defined here, once, so
that the CLI offers them without importing torch."""

from __future__ import annotations

TASK_ENV_IDS = {
    "inspection": "sos/Inspection-v1",
    "pointnav": "sos/PointNav-v1",
    "tour": "sos/InspectionTour-v1",
}
"""The tasks (``SosEnv(task=...)``, ``sos-bench train --task``): inspection, the paper's reward
(``sos``); pointnav, habitat's point-goal reward (``ddppo``); tour, the inspection reward summed
over the unseen targets of a tour episode (docs/spec.md section 14); each -> its Gymnasium id."""
TASKS = tuple(TASK_ENV_IDS)
ENV_TASKS = {env_id: task for task, env_id in TASK_ENV_IDS.items()}
"""Gymnasium id -> the environment's task."""
VEC_ENVS = ("batched", "processes", "dummy", "subprocess")
"""How training steps its envs (``TrainConfig.vec_env``, ``sos-bench train --vec-env``):
batched (SosVecEnv, one batched simulator call), processes (SosProcessVecEnv: ``workers``
processes, each stepping its share in one batched call, buffers in shared memory), dummy
(DummyVecEnv), subprocess (SubprocVecEnv)."""


def register_envs() -> None:
    """Register every id of ``ENV_TASKS`` with Gymnasium (once; later calls do nothing)."""
    import gymnasium as gym

    for env_id, task in ENV_TASKS.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="sos_bench.learn.envs:SosEnv", kwargs={"task": task})
