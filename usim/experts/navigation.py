"""Navigation experts: go to a landmark, follow a path (pipe inspection, ship scan).

What the camera policy can imitate (DESIGN.md): the vehicle turns to face where it is going, so the goal or
the structure leading to it is in the forward camera; if the goal is not in view at the start the expert
searches by turning in place in one fixed direction (a behaviour that needs no hidden knowledge), then goes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usim.experts.base import NO_SHIFT, Expert, GoalShift
from usim.experts.control import LOSGuidance, wrap_angle, yaw_of
from usim.experts.task_view import TaskView

LOOK_BLEND_RAD = 0.8  # how far (rad) a survey turns from its path toward the structure
SEARCH_YAW_RATE = 0.45  # rad/s, turning left in place while the goal is not in view


CLIMB_STEP_M = 1.0  # each time the vehicle is found stuck, fly this much higher (up to CLIMB_MAX_M)
CLIMB_MAX_M = 4.0
BACK_OFF_S = 3.0
CLIMB_UNTIL_M = 2.5  # horizontal distance to the waypoint below which the climb is given up again


@dataclass
class Unstick:
    """Blocked by a structure (commanded to move, hardly moving for ``after_s``): go over it.

    What a camera policy can imitate too: the obstacle fills the view and the vehicle rises.
    """

    after_s: float = 2.5
    min_speed: float = 0.06
    stuck_s: float = 0.0

    def update(self, climb: float, speed: float, dt: float) -> float:
        self.stuck_s = self.stuck_s + dt if speed < self.min_speed else max(0.0, self.stuck_s - 2 * dt)
        if self.stuck_s > self.after_s:
            self.stuck_s = 0.0
            return min(climb + CLIMB_STEP_M, CLIMB_MAX_M)
        return climb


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
            seen = self.view.look_at()
            if (
                self.view.in_view(goal if seen is None else seen)
                or self.search_s > 2 * np.pi / SEARCH_YAW_RATE + 2
            ):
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
        self.climb = 0.0
        self.backing_s = 0.0
        self._cmd_speed = 0.0
        self.unstick = Unstick()
        # A start turned away from the structure: turn left in place until it is in the forward cameras.
        self.search_s = 0.0
        self.searching = not self._structure_in_view()
        self.search_hold = self._state[0].copy()

    def _structure_in_view(self) -> bool:
        look = self.view.look_at()
        return self.view.in_view(self.waypoints[0] if look is None else look)

    def plan(self, obs, info):
        pos, _, v, _ = self._state
        if self.searching:
            self.search_s += self.dt
            if self._structure_in_view() or self.search_s > 2 * np.pi / SEARCH_YAW_RATE + 2:
                self.searching = False
            else:
                return
        task_index = self.view.get("waypoint_index")  # the task's own count of reached waypoints
        if isinstance(task_index, int | np.integer):
            new, self.aim, _ = self.los.step(pos, self.waypoints, int(task_index), advance=False)
        else:
            new, self.aim, _ = self.los.step(pos, self.waypoints, self.index)
        if new != self.index:
            self.climb = 0.0
        self.index = new
        if self.backing_s > 0.0:
            self.backing_s -= self.dt
        else:
            # Only "stuck" while the label asks to move (not while turning in place toward the path).
            speed = float(np.linalg.norm(v)) if self._cmd_speed > 0.2 else np.inf
            climb = self.unstick.update(self.climb, speed, self.dt)
            if climb != self.climb:  # blocked: back away from it for a moment, then go on higher
                self.climb, self.backing_s = climb, BACK_OFF_S
        if np.linalg.norm((self.waypoints[self.index] - pos)[:2]) > CLIMB_UNTIL_M:
            self.aim = self.aim + np.array([0.0, 0.0, self.climb])

    def command(self, shift: GoalShift) -> np.ndarray:
        a = np.zeros(13, np.float32)
        a[:5] = self.view.arm_stow()
        pos, R, _, _ = self._state
        look = self.view.look_at()
        last = self.index >= len(self.waypoints) - 1
        if self.searching:  # hold depth and place, turn left
            if self._labelling:
                self._cmd_speed = 0.0
            v, _ = self.goto_setpoints(self.search_hold, None, NO_SHIFT, face_goal_beyond=np.inf)
            a[5:] = self.thrusters(v, SEARCH_YAW_RATE)
            return a
        if self.backing_s > 0.0:  # reverse away from the obstruction and rise, still facing the path
            d = self.aim - pos
            away = -d[:2] / max(float(np.linalg.norm(d[:2])), 1e-6)
            v_w = np.array([0.35 * away[0], 0.35 * away[1], 0.3])
            r = float(np.clip(1.2 * wrap_angle(np.arctan2(d[1], d[0]) - yaw_of(R)), -0.6, 0.6))
            a[5:] = self.thrusters(R.T @ v_w, r)
            return a
        v, r = self.goto_setpoints(
            self.aim, None, shift, cruise=self.cruise, face_goal_beyond=0.3 if last else 0.0
        )
        if self._labelling:
            self._cmd_speed = float(np.linalg.norm(v))
        if look is not None:
            # Turn part-way toward the structure being surveyed so it stays in the forward cameras.
            d_path = self.aim + shift.offset - pos
            path_heading = float(np.arctan2(d_path[1], d_path[0]))
            d = look - pos
            toward = float(wrap_angle(np.arctan2(d[1], d[0]) - path_heading))
            want = path_heading + float(np.clip(toward, -LOOK_BLEND_RAD, LOOK_BLEND_RAD)) + shift.yaw
            r = float(np.clip(1.2 * wrap_angle(want - yaw_of(R)), -0.6, 0.6))
            v_w = self.goto_world_velocity(self.aim, shift)
            v = R.T @ v_w
        a[5:] = self.thrusters(v, r)
        return a

    def goto_world_velocity(self, aim: np.ndarray, shift: GoalShift) -> np.ndarray:
        pos = self._state[0]
        d = aim + shift.offset - pos
        v = np.zeros(3)
        n = float(np.linalg.norm(d[:2]))
        v[:2] = d[:2] / max(n, 1e-6) * min(self.cruise, 0.6 * n)
        v[2] = float(np.clip(0.9 * d[2], -0.4, 0.4))
        return v
