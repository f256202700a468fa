"""The episode-source seam: what the collector needs from a simulator + expert, and nothing more.

The collector only ever sees :class:`EpisodeSource`. The real one drives ``usim.make`` with the task's
expert (``usim_source.py``); a deterministic synthetic one (``fake_source.py``) lets the whole pipeline
(workers, segments, resume, merge, meta files, DataLoader reading) be tested without the simulator.
Frames stream out through a callback so a 450 s episode never has to sit in memory.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

CUT_SHORT = "cut_short"  # the failure reason of an episode stopped by the max_duration_s override

Frame = dict[str, Any]
"""One dataset frame in the project's observation format (DESIGN.md): camera images under
``observation.images.<ego|wrist|left|right>``, ``observation.state`` (29,), ``action`` (13,),
``action_executed`` (13,), ``observation.target_pose`` (6,), ``task`` (the instruction)."""


@dataclass(frozen=True)
class TaskInfo:
    task_id: str
    category: str  # grasping | navigation | transport | tracking
    scene: str
    robot: str  # arm | stereo
    max_duration_s: float
    in_presets: bool = True  # presets cover the paper's tasks; development tasks need tasks=[...]


@dataclass
class EpisodeOutcome:
    """How one episode ended; ``success`` False with a ``failure`` reason means it is dropped by default."""

    success: bool
    failure: str | None
    num_frames: int
    duration_s: float
    path_length: float
    shortest_path_length: float
    instruction: str


class EpisodeSource(Protocol):
    def catalogue(self) -> dict[str, TaskInfo]:
        """Every task this source can run, by id, in a stable order."""
        ...

    def run_episode(
        self, task_id: str, seed: int, on_frame: Callable[[Frame], None], max_duration_s: float | None = None
    ) -> EpisodeOutcome:
        """Run one episode from ``seed``, handing each frame to ``on_frame`` as it is produced."""
        ...

    def close(self) -> None: ...


SOURCES = {
    "usim": "usim.collect.usim_source:UsimSource",
    "fake": "usim.collect.fake_source:FakeSource",
}


def make_source(name: str, image_size: int, noise: bool = True) -> EpisodeSource:
    """Build a source by name (importable in spawned workers, hence names rather than objects)."""
    if name not in SOURCES:
        raise KeyError(f"unknown episode source {name!r}; valid: {sorted(SOURCES)}")
    module_name, cls_name = SOURCES[name].split(":")
    cls = getattr(importlib.import_module(module_name), cls_name)
    return cls(image_size=image_size, noise=noise)
