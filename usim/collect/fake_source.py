"""A deterministic synthetic episode source with the real one's shape, for tests and write benchmarks.

Twenty fake tasks with the paper's category mix (12 grasping, 6 navigation on the stereo robot,
1 transport, 1 tracking). Every value is a pure function of (task, seed, frame), so a rerun or a
resumed run produces byte-identical episodes. Images are smooth moving patterns, which compress like
renders do (random noise would make the encoder look far slower than it is).

Test hooks, read from the environment so they reach spawned workers:
``USIM_FAKE_CRASH_AT=<n>`` hard-exits the process (as a kill would) at frame 5 of its n-th episode;
``USIM_FAKE_FAIL_SEEDS_MOD=<m>`` makes every seed with ``seed % m == 0`` a failed episode.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

from usim.collect.features import ACTION_DIM, FPS, STATE_DIM
from usim.collect.source import CUT_SHORT, EpisodeOutcome, Frame, TaskInfo

# category -> (mean, std) duration in seconds, the paper's Table II.
_DURATIONS = {
    "grasping": (37.5, 8.7),
    "navigation": (44.4, 24.3),
    "transport": (51.1, 5.0),
    "tracking": (35.5, 2.5),
}


def _catalogue() -> dict[str, TaskInfo]:
    tasks: list[TaskInfo] = []
    for obj in ("Blue", "BlueX", "Pipe0", "Pipe1", "Red", "RedX"):
        for scene in ("Factory", "Shallow"):
            tasks.append(TaskInfo(f"FakePick{obj}-{scene}", "grasping", scene.lower(), "arm", 180.0))
    for name, scene in (
        ("GotoCharge", "solar_station"),
        ("GotoTower", "lake"),
        ("InspectPipe-Pool", "pool"),
        ("InspectPipe-Sea", "pipeline"),
        ("ScanShip-Ancient", "ancient_wreck"),
        ("ScanShip-Modern", "modern_wreck"),
    ):
        tasks.append(TaskInfo(f"Fake{name}", "navigation", scene, "stereo", 300.0))
    tasks.append(TaskInfo("FakeTransferRed-Shallow", "transport", "seabed", "arm", 240.0))
    tasks.append(TaskInfo("FakeFollowBoat", "tracking", "sea_surface", "stereo", 240.0))
    return {t.task_id: t for t in tasks}


class FakeSource:
    def __init__(self, image_size: int = 64, noise: bool = True):
        self.image_size = image_size
        self.noise = noise
        self._tasks = _catalogue()
        self._episodes_started = 0
        yy, xx = np.mgrid[0:image_size, 0:image_size].astype(np.float32) / image_size
        self._yy, self._xx = yy, xx

    def catalogue(self) -> dict[str, TaskInfo]:
        return dict(self._tasks)

    def _image(self, phase: float, hue: float) -> np.ndarray:
        r = 0.5 + 0.5 * np.sin(2 * np.pi * (self._xx + phase))
        g = 0.5 + 0.5 * np.sin(2 * np.pi * (self._yy * 1.5 - phase + hue))
        b = np.full_like(r, 0.3 + 0.4 * hue)
        return (np.stack([r, g, b], axis=-1) * 255).astype(np.uint8)

    def run_episode(
        self, task_id: str, seed: int, on_frame: Callable[[Frame], None], max_duration_s: float | None = None
    ) -> EpisodeOutcome:
        if task_id not in self._tasks:
            raise KeyError(f"unknown task {task_id!r}; valid: {sorted(self._tasks)}")
        info = self._tasks[task_id]
        self._episodes_started += 1
        crash_at = int(os.environ.get("USIM_FAKE_CRASH_AT", "0"))
        rng = np.random.default_rng(seed)
        mean, std = _DURATIONS[info.category]
        duration = float(np.clip(rng.normal(mean, std), 5.0, info.max_duration_s))
        cut = max_duration_s is not None and max_duration_s < duration
        if cut:
            duration = max_duration_s
        n = max(1, int(round(duration * FPS)))
        fail_mod = int(os.environ.get("USIM_FAKE_FAIL_SEEDS_MOD", "0"))
        failure = "expert_failed" if fail_mod and seed % fail_mod == 0 else (CUT_SHORT if cut else None)
        hue = float(rng.uniform())
        weights = rng.normal(size=(STATE_DIM,)).astype(np.float32)
        instruction = f"{info.category} task {task_id} (variant {int(rng.integers(3))})"
        names = ("ego", "wrist") if info.robot == "arm" else ("left", "right")
        speed = 0.5 + float(rng.uniform())
        path = 0.0
        for t in range(n):
            if crash_at and self._episodes_started == crash_at and t == 5:
                os._exit(137)  # simulate SIGKILL: no cleanup, no finalize
            s = t / FPS
            state = np.sin(weights * s + seed % 97).astype(np.float32)
            label = np.tanh(np.sin(np.arange(ACTION_DIM, dtype=np.float32) + 0.3 * s + hue)).astype(
                np.float32
            )
            executed = label.copy()
            if self.noise and (t // 20) % 3 == 2:
                executed = np.clip(label + 0.2 * np.cos(3 * s + np.arange(ACTION_DIM)), -1, 1).astype(
                    np.float32
                )
            target = np.array([5 - s * speed / 2, np.sin(s), 0.1, 0.0, 0.0, 0.2 * s], dtype=np.float32)
            path += speed * 0.1
            on_frame(
                {
                    f"observation.images.{names[0]}": self._image(0.02 * t, hue),
                    f"observation.images.{names[1]}": self._image(-0.03 * t, 1 - hue),
                    "observation.state": state,
                    "action": label,
                    "action_executed": executed,
                    "observation.target_pose": target,
                    "task": instruction,
                }
            )
        return EpisodeOutcome(
            success=failure is None,
            failure=failure,
            num_frames=n,
            duration_s=n / FPS,
            path_length=path,
            shortest_path_length=path * 0.8,
            instruction=instruction,
        )

    def close(self) -> None:
        pass
