"""The paper's online protocol: which tasks, how many trials each, and each trial's seed.

40 trials per task, 20 for the four inspection/scan tasks and the tracking task: 15 × 40 + 5 × 20 = 700.
Seeds come from ``usim.seeds.eval_seed(task_id, trial)`` so every policy faces identical start states, in a
range disjoint from data collection's.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from usim.seeds import eval_seed

from .config import ConfigError

CATEGORIES = ("navigation", "grasping", "transport", "tracking")
TWENTY_TRIAL_TASKS = frozenset(
    {"InspectPipe-Pool", "InspectPipe-Sea", "ScanShip-Ancient", "ScanShip-Modern", "FollowBoat"}
)
# The paper's twenty tasks. ``tasks=all`` means these; tasks registered beyond them (e.g. a test basin)
# run only when named, or with ``tasks=registered``.
PAPER_TASKS = (
    *(
        f"Pick{o}-{s}"
        for o in ("Blue", "BlueX", "Pipe0", "Pipe1", "Red", "RedX")
        for s in ("Factory", "Shallow")
    ),
    "GotoChargeStation",
    "GotoWaterTower",
    "InspectPipe-Pool",
    "InspectPipe-Sea",
    "ScanShip-Ancient",
    "ScanShip-Modern",
    "TransferRed-Shallow",
    "FollowBoat",
)
PAPER_TRIALS_DEFAULT = 40
PAPER_TRIALS_SHORT = 20


@dataclass(frozen=True)
class TaskSpec:
    task_id: str
    category: str
    in_protocol: bool = True  # part of tasks=all (False: a registered extra, run only when named)


@dataclass(frozen=True)
class TrialJob:
    """One closed-loop trial to run."""

    task_id: str
    category: str
    trial: int
    seed: int

    @property
    def key(self) -> tuple[str, int]:
        return (self.task_id, self.trial)


def load_callable(spec: str) -> Callable[..., Any]:
    """``"package.module:attr"`` (or ``"package.module.attr"``) -> the attribute."""
    module, sep, attr = spec.partition(":")
    if not sep:
        module, _, attr = spec.rpartition(".")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as err:
        raise ConfigError(f"cannot load {spec!r}: {err}") from err


def usim_catalogue() -> list[TaskSpec]:
    """The tasks registered in ``usim.tasks`` (id and category)."""
    import usim.tasks as tasks_mod

    return [
        TaskSpec(tid, tasks_mod.get_task(tid).category, in_protocol=tid in PAPER_TASKS)
        for tid in tasks_mod.list_tasks()
    ]


def paper_trials(task_id: str) -> int:
    return PAPER_TRIALS_SHORT if task_id in TWENTY_TRIAL_TASKS else PAPER_TRIALS_DEFAULT


def select_tasks(spec: str, catalogue: Sequence[TaskSpec]) -> list[TaskSpec]:
    """``all`` | ``registered`` | a category | comma-separated ids -> task specs, in catalogue order.

    ``all`` is the protocol's tasks (usim: the paper's twenty); a category is ``all`` restricted to it;
    ``registered`` adds the catalogue's extras (tasks outside the protocol, e.g. a test basin).
    """
    by_id = {t.task_id: t for t in catalogue}
    paper = [t for t in catalogue if t.in_protocol]
    spec = spec.strip()
    if spec == "registered":
        return list(catalogue)
    if spec == "all":
        return paper
    if spec in CATEGORIES:
        chosen = [t for t in paper if t.category == spec]
        if not chosen:
            raise ConfigError(f"no registered task in category {spec!r}")
        return chosen
    ids = [s.strip() for s in spec.split(",") if s.strip()]
    unknown = [i for i in ids if i not in by_id]
    if unknown or not ids:
        names = ", ".join(unknown) if unknown else repr(spec)
        raise ConfigError(
            f"unknown task(s) {names}; valid: all, registered, "
            f"{', '.join(CATEGORIES)}, or ids: {', '.join(by_id)}"
        )
    return [by_id[i] for i in dict.fromkeys(ids)]


def build_jobs(tasks: Sequence[TaskSpec], trials: str | int) -> list[TrialJob]:
    """Every (task, trial) of the protocol; ``trials`` is ``"paper"`` or a per-task count."""
    jobs = []
    for t in tasks:
        n = paper_trials(t.task_id) if str(trials) == "paper" else int(trials)
        jobs.extend(TrialJob(t.task_id, t.category, i, eval_seed(t.task_id, i)) for i in range(n))
    return jobs
