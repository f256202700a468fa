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
PAPER_TRIALS_DEFAULT = 40
PAPER_TRIALS_SHORT = 20


@dataclass(frozen=True)
class TaskSpec:
    task_id: str
    category: str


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

    return [TaskSpec(tid, tasks_mod.get_task(tid).category) for tid in tasks_mod.list_tasks()]


def paper_trials(task_id: str) -> int:
    return PAPER_TRIALS_SHORT if task_id in TWENTY_TRIAL_TASKS else PAPER_TRIALS_DEFAULT


def select_tasks(spec: str, catalogue: Sequence[TaskSpec]) -> list[TaskSpec]:
    """``all`` | a category | comma-separated ids -> task specs, in catalogue order."""
    by_id = {t.task_id: t for t in catalogue}
    spec = spec.strip()
    if spec == "all":
        return list(catalogue)
    if spec in CATEGORIES:
        chosen = [t for t in catalogue if t.category == spec]
        if not chosen:
            raise ConfigError(f"no registered task in category {spec!r}")
        return chosen
    ids = [s.strip() for s in spec.split(",") if s.strip()]
    unknown = [i for i in ids if i not in by_id]
    if unknown or not ids:
        raise ConfigError(
            f"unknown task(s) {', '.join(unknown) or spec!r}; valid: all, {', '.join(CATEGORIES)}, "
            f"or ids: {', '.join(by_id)}"
        )
    return [by_id[i] for i in dict.fromkeys(ids)]


def build_jobs(tasks: Sequence[TaskSpec], trials: str | int) -> list[TrialJob]:
    """Every (task, trial) of the protocol; ``trials`` is ``"paper"`` or a per-task count."""
    jobs = []
    for t in tasks:
        n = paper_trials(t.task_id) if str(trials) == "paper" else int(trials)
        jobs.extend(TrialJob(t.task_id, t.category, i, eval_seed(t.task_id, i)) for i in range(n))
    return jobs
