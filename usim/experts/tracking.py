"""Tracking expert: follow a moving target (the boat) at a stand-off, facing it so it stays in view.

The stand-off point lies on the line from the target to the vehicle, ``follow_distance`` away, so the
vehicle never has to know where the boat is heading beyond what it sees move; the target's velocity
(finite differences of its ground-truth position) is fed forward, as a tracker would from the image motion.
"""

from __future__ import annotations

import numpy as np

from usim.experts.base import Expert, GoalShift
from usim.experts.control import wrap_angle, yaw_of
from usim.experts.task_view import TaskView


class FollowExpert(Expert):
    default_follow_distance = 3.0
    default_depth_below_target = 1.5
    min_depth = 0.7  # stay this far under the surface (z = 0)
    cruise = 1.0

    def on_reset(self, obs, info):
        self.view = TaskView(self.task, self.sim)
        safety = self.view.get("safety_distance_m", "safety_distance")
        d = self.view.get("follow_distance_m", "follow_distance")
        if d is None:
            d = 0.6 * float(safety) if safety is not None else self.default_follow_distance
        self.follow_distance = float(d)
        self.depth_below = float(self.view.get("follow_depth_below_m") or self.default_depth_below_target)
        self.prev = self.view.target()[0]
        self.v_target = np.zeros(3)

    def plan(self, obs, info):
        p = self.view.target()[0]
        v = (p - self.prev) / self.dt
        self.v_target = 0.7 * self.v_target + 0.3 * v  # smoothed: the image motion a tracker would see
        self.prev = p

    def _standoff(self, shift: GoalShift) -> tuple[np.ndarray, float]:
        pos = self._state[0]
        tgt = self.view.target()[0] + shift.offset
        d = tgt - pos
        dh = float(np.linalg.norm(d[:2]))
        u = d[:2] / max(dh, 1e-6)
        goal = np.empty(3)
        goal[:2] = tgt[:2] - self.follow_distance * u
        goal[2] = min(tgt[2] - self.depth_below, -self.min_depth)
        return goal, float(np.arctan2(d[1], d[0]))

    def command(self, shift: GoalShift) -> np.ndarray:
        a = np.zeros(13, np.float32)
        a[:5] = self.view.arm_stow()
        goal, face = self._standoff(shift)
        v_ff = self.v_target.copy()
        v_ff[2] = 0.0
        v, _ = self.goto_setpoints(goal, None, shift, cruise=self.cruise, face_goal_beyond=np.inf, v_ff=v_ff)
        yaw = yaw_of(self._state[1])
        r = float(np.clip(1.5 * wrap_angle(face + shift.yaw - yaw), -0.8, 0.8))
        a[5:] = self.thrusters(v, r)
        return a
