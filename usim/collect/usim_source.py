"""The real episode source: ``usim.make(task)`` driven by ``usim.experts.make_expert(env, noise, seed)``.

Frame t holds the observation at t, the expert's label and the executed command applied from t to t+0.1 s,
and the CAP target from ``info`` at t (DESIGN.md).

Each episode gets a freshly built env (~0.5 s, a few % of an episode): a reused env carried sensor state
over its reset (frame 0's ``imu_la`` held the last episode's acceleration), so episodes were not
reproducible from their seed alone. ``reuse_envs=True`` restores the cache once that is fixed upstream.
"""

from __future__ import annotations

from collections.abc import Callable

from usim.collect.features import FPS
from usim.collect.source import CUT_SHORT, EpisodeOutcome, Frame, TaskInfo

_NON_PRESET_MARKERS = ("Test",)  # development tasks (e.g. GotoPoint-TestBasin) stay out of the presets


class UsimSource:
    reuse_envs = False

    def __init__(self, image_size: int = 128, noise: bool = True):
        self.image_size = image_size
        self.noise = noise
        self._envs: dict = {}

    def catalogue(self) -> dict[str, TaskInfo]:
        from usim.tasks import get_task, list_tasks

        out = {}
        for task_id in list_tasks():
            cls = get_task(task_id)
            in_presets = getattr(cls, "paper", not any(m in task_id for m in _NON_PRESET_MARKERS))
            out[task_id] = TaskInfo(
                task_id, cls.category, cls.scene, cls.robot, float(cls.max_duration_s), bool(in_presets)
            )
        return out

    def _env(self, task_id: str):
        if not self.reuse_envs:
            self.close()
        if task_id not in self._envs:
            import usim

            self._envs[task_id] = usim.make(task_id, image_size=self.image_size, render_mode=None)
        return self._envs[task_id]

    def run_episode(
        self, task_id: str, seed: int, on_frame: Callable[[Frame], None], max_duration_s: float | None = None
    ) -> EpisodeOutcome:
        from usim.experts import make_expert

        env = self._env(task_id)
        obs, info = env.reset(seed=seed)
        expert = make_expert(env, noise=self.noise, seed=seed)
        expert.reset(obs, info)
        limit = None if max_duration_s is None else max(1, int(round(max_duration_s * FPS)))
        n = 0
        terminated = truncated = False
        while True:
            label, executed = expert.act(obs, info)
            frame = {k: v for k, v in obs.items() if k.startswith("observation.")}
            frame["action"] = label
            frame["action_executed"] = executed
            frame["observation.target_pose"] = info["target_pose"]
            frame["task"] = obs["task"]
            on_frame(frame)
            n += 1
            obs, _, terminated, truncated, info = env.step(executed)
            if terminated or truncated or (limit is not None and n >= limit):
                break
        success = bool(info.get("success", False))
        failure = None if success else (info.get("failure") or ("timeout" if truncated else CUT_SHORT))
        return EpisodeOutcome(
            success=success,
            failure=failure,
            num_frames=n,
            duration_s=n / FPS,
            path_length=float(info.get("path_length", 0.0)),
            shortest_path_length=float(info.get("shortest_path_length", 0.0)),
            instruction=str(obs.get("task", "")),
        )

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()
