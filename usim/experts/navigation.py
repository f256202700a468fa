"""Navigation experts: go to a landmark, follow a path (pipe inspection, ship scan).

What the camera policy can imitate (DESIGN.md): the vehicle turns to face where it is going, so the goal or
the structure leading to it is in the forward camera; if the goal is not in view at the start the expert
searches by turning in place in one fixed direction (a behaviour that needs no hidden knowledge), then goes.
"""

from __future__ import annotations

import numpy as np

from usim.experts.base import NO_SHIFT, Expert, GoalShift
from usim.experts.control import LOSGuidance, wrap_angle, yaw_of
from usim.experts.task_view import TaskView

SEARCH_YAW_RATE = 0.45  # rad/s, turning left in place while the goal is not in view


class GotoExpert(Expert):
    """Search (turn left until the goal is in view) → travel facing the goal → stop inside the radius."""

    cruise = 0.9

    def on_reset(self, obs, info):
        self.view = TaskView(self.task, self.sim)
        self.phase = "search"
        self.search_s = 0.0

    def plan(self, obs, info):
        goal = self.view.goal()
        if self.phase == "search":
            self.search_s += self.dt
            if self.view.in_view(goal) or self.search_s > 2 * np.pi / SEARCH_YAW_RATE + 2:
                self.phase = "go"

    def command(self, shift: GoalShift) -> np.ndarray:
        a = np.zeros(13, np.float32)
        a[:5] = self.view.arm_stow()
        goal = self.view.goal()
        if self.phase == "search":
            pos = self._state[0]
            v, _ = self.goto_setpoints(np.array([pos[0], pos[1], goal[2]]), None, NO_SHIFT)
            a[5:] = self.thrusters(v * np.array([0, 0, 1.0]), SEARCH_YAW_RATE)
            return a
        v, r = self.goto_setpoints(goal, None, shift, cruise=self.cruise, face_goal_beyond=0.6)
        a[5:] = self.thrusters(v, r)
        return a


class PathExpert(Expert):
    """LOS guidance along the task's waypoints (pipe inspection, ship scan), facing along the path — or
    toward the task's ``look_at`` point (the wreck) when it has one, moving sideways around it."""

    cruise = 0.7

    def on_reset(self, obs, info):
        self.view = TaskView(self.task, self.sim)
        self.waypoints = self.view.waypoints()
        self.index = 0
        self.los = LOSGuidance(lookahead=2.0, acceptance_radius=1.0)
        self.aim = self.waypoints[0]

    def plan(self, obs, info):
        pos = self._state[0]
        self.index, self.aim, _ = self.los.step(pos, self.waypoints, self.index)

    def command(self, shift: GoalShift) -> np.ndarray:
        a = np.zeros(13, np.float32)
        a[:5] = self.view.arm_stow()
        pos, R, _, _ = self._state
        look = self.view.look_at()
        aim = self.aim
        last = self.index >= len(self.waypoints) - 1
        if look is None:
            v, r = self.goto_setpoints(
                aim, None, shift, cruise=self.cruise, face_goal_beyond=0.3 if last else 0.0
            )
        else:
            d = look + shift.offset[:3] - pos
            want = float(np.arctan2(d[1], d[0])) + shift.yaw
            v, _ = self.goto_setpoints(aim, None, shift, cruise=self.cruise, face_goal_beyond=1e9)
            r = float(np.clip(1.2 * wrap_angle(want - yaw_of(R)), -0.6, 0.6))
        a[5:] = self.thrusters(v, r)
        return a
