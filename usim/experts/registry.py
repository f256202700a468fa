"""Which expert drives which task: by the task's own ``expert`` attribute, its id prefix, or its category."""

from __future__ import annotations

from usim.experts.base import Expert
from usim.experts.grasping import GraspExpert, TransportExpert
from usim.experts.navigation import GotoExpert, PathExpert
from usim.experts.tracking import FollowExpert

BY_NAME: dict[str, type[Expert]] = {
    "grasp": GraspExpert,
    "transport": TransportExpert,
    "goto": GotoExpert,
    "path": PathExpert,
    "follow": FollowExpert,
}
# Id prefixes of the paper's tasks, checked in order; a task may also name its expert (``expert = "path"``).
BY_PREFIX: tuple[tuple[str, type[Expert]], ...] = (
    ("Pick", GraspExpert),
    ("Transfer", TransportExpert),
    ("Transport", TransportExpert),
    ("Goto", GotoExpert),
    ("GoTo", GotoExpert),
    ("Inspect", PathExpert),
    ("Scan", PathExpert),
    ("Follow", FollowExpert),
    ("Track", FollowExpert),
)
BY_CATEGORY: dict[str, type[Expert]] = {
    "grasping": GraspExpert,
    "transport": TransportExpert,
    "navigation": GotoExpert,
    "tracking": FollowExpert,
}


def expert_class_for(task) -> type[Expert]:
    """The expert class for a task instance or class; unknown explicit names list the valid ones."""
    name = getattr(task, "expert", None)
    if isinstance(name, str):
        if name not in BY_NAME:
            raise KeyError(
                f"task {getattr(task, 'id', task)!r} names expert {name!r}; valid: {sorted(BY_NAME)}"
            )
        return BY_NAME[name]
    tid = str(getattr(task, "id", "") or type(task).__name__)
    for prefix, cls in BY_PREFIX:
        if tid.startswith(prefix):
            return cls
    category = getattr(task, "category", None)
    if category in BY_CATEGORY:
        return BY_CATEGORY[category]
    raise KeyError(f"no expert for task {tid!r} (category {category!r}); categories: {sorted(BY_CATEGORY)}")


def make_expert(env, noise: bool = True, seed: int = 0, **kwargs) -> Expert:
    """The expert for ``env``'s task (``env.unwrapped.task``), with noise injection seeded by ``seed``."""
    task = getattr(env, "unwrapped", env).task
    return expert_class_for(task)(env, noise=noise, seed=seed, **kwargs)


NON_PAPER_MARKERS = ("Test",)  # development tasks (GotoPoint-TestBasin) are not among the paper's twenty


def task_ids(include_dev: bool = False) -> list[str]:
    """The paper's task ids (the report's ``tasks=all``); ``include_dev`` adds development tasks."""
    from usim.tasks.base import get_task, list_tasks

    out = []
    for tid in list_tasks():
        paper = getattr(get_task(tid), "paper", not any(m in tid for m in NON_PAPER_MARKERS))
        if paper or include_dev:
            out.append(tid)
    return out
