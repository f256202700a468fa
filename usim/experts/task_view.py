"""What the experts read from a task, in one place: goal points, waypoints, objects, arm joint mapping.

Tasks expose their ground truth under a few names (methods taking ``sim`` or plain attributes); this view
looks them up so the experts stay independent of how each task stores it, and fails with a clear message
naming what it looked for when a task exposes none of them.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def _lookup(task: Any, sim: Any, names: tuple[str, ...]) -> Any:
    for name in names:
        v = getattr(task, name, None)
        if v is None:
            continue
        if callable(v):
            try:
                v = v(sim)
            except TypeError:
                v = v()
        if v is not None:
            return v
    return None


class TaskView:
    def __init__(self, task: Any, sim: Any):
        self.task = task
        self.sim = sim
        self._arm_lo, self._arm_hi = _arm_ranges(sim)

    def get(self, *names: str, required: bool = False) -> Any:
        v = _lookup(self.task, self.sim, names)
        if v is None and required:
            raise AttributeError(
                f"task {type(self.task).__name__} exposes none of {names} that this expert needs"
            )
        return v

    def target(self) -> tuple[np.ndarray, np.ndarray]:
        pos, R = self.task.target_world(self.sim)
        return np.asarray(pos, float), np.asarray(R, float)

    def goal(self) -> np.ndarray:
        """Where the vehicle must get to (the goal point if the task has one apart from its CAP target)."""
        g = self.get("goal_position", "goal_pos", "goal_point", "goal")
        if g is None:
            return self.target()[0]
        return np.asarray(g, float).reshape(3)

    def waypoints(self) -> np.ndarray:
        w = self.get("waypoints", "waypoints_world", "route", required=True)
        w = np.asarray(w, float)
        if w.ndim != 2 or w.shape[1] != 3 or len(w) < 1:
            raise ValueError(f"waypoints must be (N, 3), got shape {w.shape}")
        return w

    def look_at(self) -> np.ndarray | None:
        p = self.get("look_at", "look_at_point", "inspect_center", "center", "_look")
        return None if p is None else np.asarray(p, float).reshape(3)

    def in_view(self, point: np.ndarray, camera: str | None = None) -> bool:
        fn = getattr(self.sim, "in_view", None)
        if fn is None:
            return True
        cams = [camera] if camera else self.forward_cameras()
        for c in cams:
            try:
                # Field of view only: the target's own geometry must not count as hiding it.
                if fn(np.asarray(point, float), c, occlusion=False):
                    return True
            except (KeyError, ValueError):
                continue
        return False

    def forward_cameras(self) -> list[str]:
        robot = getattr(self.task, "robot", "arm")
        return ["left", "right"] if robot == "stereo" else ["ego"]

    # -- arm --------------------------------------------------------------------------------------------
    def joints_to_action(self, q: np.ndarray) -> np.ndarray:
        """Joint targets (rad, jaws m) -> normalised commands in [-1, 1] (linear over each joint's range)."""
        q = np.asarray(q, float)
        return np.clip(2 * (q - self._arm_lo) / (self._arm_hi - self._arm_lo) - 1, -1, 1).astype(np.float32)

    def action_to_joints(self, u: np.ndarray) -> np.ndarray:
        return self._arm_lo + (np.asarray(u, float) + 1) / 2 * (self._arm_hi - self._arm_lo)

    def arm_stow(self) -> np.ndarray:
        """Arm folded up under the hull, jaws closed: out of the forward camera and of the way."""
        return self.joints_to_action(np.array([0.0, 0.0, self._arm_hi[2], 0.0, self._arm_lo[4]]))


def _arm_ranges(sim: Any) -> tuple[np.ndarray, np.ndarray]:
    params = getattr(sim, "params", None) or getattr(sim, "robot_params", None)
    arm = getattr(params, "arm", None)
    if arm is None:
        from usim.robot.params import ArmParams

        arm = ArmParams()
    lo = np.array([j.lower for j in arm.joints], float)
    hi = np.array([j.upper for j in arm.joints], float)
    return lo, hi
