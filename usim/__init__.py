"""USIM: the underwater simulator (BlueROV2 Heavy + arm in MuJoCo), its scenes, tasks and environment.

``usim.make(task_id, **options)`` builds a gymnasium env; ``gymnasium.make("usim/<TaskId>-v0")`` works after
``import usim`` (every registered task is registered with gymnasium on import).
"""

import os

# Headless EGL unless the user chose a backend: it must be set before mujoco's first import, which the
# imports below trigger, so every entry point (collect workers, experts, sim_eval) renders without a display.
os.environ.setdefault("MUJOCO_GL", "egl")

from usim.env import UsimEnv, make, register_gym_envs
from usim.sim import SimConfig, Simulator, relative_pose
from usim.tasks.base import Task, TaskStatus, get_task, list_tasks, register_task

register_gym_envs()

__all__ = [
    "SimConfig",
    "Simulator",
    "Task",
    "TaskStatus",
    "UsimEnv",
    "get_task",
    "list_tasks",
    "make",
    "register_gym_envs",
    "register_task",
    "relative_pose",
]
