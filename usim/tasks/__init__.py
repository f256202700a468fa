"""Tasks: the ``Task`` base class, the registry, and every task module of this package (imported here so
that ``get_task``/``list_tasks`` see them; a new task only needs a module next to this file)."""

import importlib
import pkgutil

from usim.tasks.base import CATEGORIES, Task, TaskStatus, get_task, list_tasks, register_task

__all__ = ["CATEGORIES", "Task", "TaskStatus", "get_task", "list_tasks", "register_task"]

for _m in pkgutil.iter_modules(__path__):
    if _m.name != "base" and not _m.name.startswith("_"):
        importlib.import_module(f"{__name__}.{_m.name}")
