"""Manipulation experts: (search →) approach → align → descend → grasp → lift → relocate (→ release).

The episode starts away from the work area: if the object's place is not in the ego camera's field of view
the expert first turns left in place until it is (a search a camera policy can imitate: turn until the work
area shows); the approach keeps its altitude until 2 m from the object, then comes down to the hover point.

The vehicle does the gross motion and holds station; the arm's inverse kinematics (on the simulator's own
kinematic model) puts the point between the jaws on the object's grasp point and the wrist roll turns the
jaws across the part they close on. A failed grasp (the object is not between the jaws once they are shut,
or drops out during the lift) sends the expert back to align — the re-grasp is itself a recovery demo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usim.experts.arm_ik import MujocoArmIK
from usim.experts.base import NO_SHIFT, Expert, GoalShift
from usim.experts.control import wrap_angle, yaw_of, yaw_rotation
from usim.experts.noise import NoiseConfig
from usim.experts.task_view import TaskView

ARM_IK_JOINTS = ["arm_yaw", "arm_shoulder", "arm_elbow"]
GRASP_SITE = "grasp"
READY_Q = np.array([0.0, 0.9, 0.7])  # forearm pointing down, jaws under the front of the hull
FINGER_BEYOND_SITE = 0.032  # m, jaw tips below the grasp site (0.4 of the 8 cm finger)
IK_REST = 1e-3  # m² per rad²: 1 cm of reach is worth ~0.3 rad of posture change
DESCEND_MAX_OFFSET_M = 0.025  # horizontal jaw offset above which the descent pauses
ARM_TRIM = np.array([0.35, 0.5, 0.5])  # rad the IK may move each joint away from the ready pose
BACKOFF_UP_M, BACKOFF_BACK_M = 0.35, 0.4  # after a failed grasp
FLOOR_CLEARANCE = 0.008  # m kept between the jaw tips and the surface the object rests on
SEARCH_YAW_RATE = 0.45  # rad/s, turning left in place while the work area is not in view
DESCEND_WITHIN_M = 2.0  # horizontal distance to the object below which the approach leaves its altitude


@dataclass(frozen=True)
class GraspPlan:
    point: np.ndarray  # world point the grasp site goes to
    closing_dirs: tuple[np.ndarray, ...]  # acceptable horizontal closing directions (unit, world)


def grasp_plan_for(obj_name: str, pos: np.ndarray, R: np.ndarray) -> GraspPlan:
    """Where and how to close the jaws on object ``obj_name`` (usim.objects) lying at (pos, R)."""
    from usim.objects import object_def

    od = object_def(obj_name)
    ex, ey = R[:, 0].copy(), R[:, 1].copy()
    ex[2] = ey[2] = 0.0
    ex /= max(np.linalg.norm(ex), 1e-9)
    ey /= max(np.linalg.norm(ey), 1e-9)
    height = max(0.01, FINGER_BEYOND_SITE + FLOOR_CLEARANCE - od.half_height)
    point = np.asarray(pos, float) + np.array([0.0, 0.0, height])
    if od.noun == "cross":
        # Close across one bar, beside the centre where the other bar would be in the way.
        arm = od.parts[0].size[1] + 0.025
        return GraspPlan(point + ex * arm, (ey,))
    if od.noun == "pipe":  # lying along its local y: close across it
        return GraspPlan(point, (ex,))
    return GraspPlan(point, (ex, ey))  # upright block / cylinder: either face pair


class GraspExpert(Expert):
    """Pick the task's object and carry it to the task's relocation goal (or lift and hold it)."""

    # Grasp episodes are short and half of them is delicate: perturb more often where it is allowed.
    noise_config = NoiseConfig(rate_per_s=0.25, min_gap_s=1.5, start_quiet_s=1.0)

    hover_m = 0.35  # grasp site above the grasp point while aligning
    descend_speed = 0.12
    lift_m = 0.8
    cruise = 0.5  # m/s: the arm hangs deployed (forearm down) on the way in, near the work area
    release_at_goal = False  # transport: open the jaws at the drop point

    def on_reset(self, obs, info):
        self.view = TaskView(self.task, self.sim)
        self.ik = MujocoArmIK(self.sim.model, ARM_IK_JOINTS, GRASP_SITE)
        self.obj = self._object_name()
        self.phase = "approach" if self.view.in_view(self._plan().point) else "search"
        self.phase_s = 0.0
        self.search_hold = self.sim.robot_pose()[0].copy()
        self.heading = None
        self.q_arm = READY_Q.copy()
        self.roll = 0.0
        self.jaws_open = True
        self.depth_offset = self.hover_m
        self.attempts = 0
        self.settle_s = 0.0
        self.close_hold = None
        self._lowering = False
        self.backoff_goal = None
        self.lift_z = None
        self.hold_goal = None
        self._site_offset = self.ik.site_position(self.sim.data.qpos, READY_Q)
        pos, R = self.sim.robot_pose()
        self._site_offset = R.T @ (self._site_offset - pos)  # grasp site in the body frame, ready pose

    # -- ground truth ------------------------------------------------------------------------------------
    def _object_name(self) -> str:
        from usim.objects import OBJECTS

        name = self.view.get("object_name", "obj_name", "object", "target_object")
        if isinstance(name, str):
            return name[4:] if name.startswith("obj_") else name
        tpos, _ = self.view.target()
        best, dist = None, np.inf
        for n in OBJECTS:
            try:
                p, _ = self.sim.body_pose(f"obj_{n}")
            except KeyError:
                continue
            d = float(np.linalg.norm(p - tpos))
            if d < dist:
                best, dist = n, d
        if best is None:
            raise AttributeError(f"task {type(self.task).__name__} names no object and none is in the world")
        return best

    def _plan(self) -> GraspPlan:
        pos, R = self.sim.body_pose(f"obj_{self.obj}")
        return grasp_plan_for(self.obj, pos, R)

    def _relocation_goal(self) -> np.ndarray | None:
        g = self.view.get("relocate_position", "relocation_goal", "drop_position", "goal_position", "goal")
        return None if g is None else np.asarray(g, float).reshape(3)

    def _vehicle_goal_for_site(self, site_world: np.ndarray, yaw: float) -> np.ndarray:
        return site_world - yaw_rotation(yaw) @ self._site_offset

    def _grasped(self) -> bool:
        return bool(self.sim.grasped(f"obj_{self.obj}"))

    # -- plan ----------------------------------------------------------------------------------------------
    def _goto(self, phase: str) -> None:
        self.phase, self.phase_s = phase, 0.0

    def plan(self, obs, info):
        self.phase_s += self.dt
        pos, R, v, _ = self._state
        plan = self._plan()
        yaw = yaw_of(R)
        if self.phase == "search":
            self.q_arm, self.jaws_open = READY_Q.copy(), True
            if self.view.in_view(plan.point) or self.phase_s > 2 * np.pi / SEARCH_YAW_RATE + 2:
                self._goto("approach")
        elif self.phase in ("approach", "align"):
            d = plan.point - pos
            if self.heading is None or (self.phase == "approach" and np.linalg.norm(d[:2]) > 1.2):
                self.heading = float(np.arctan2(d[1], d[0]))
            self.jaws_open, self.q_arm = True, READY_Q.copy()
            self.roll = self._roll_for(plan, self.heading + self.q_arm[0])
            goal = self._vehicle_goal_for_site(plan.point + [0, 0, self.hover_m], self.heading)
            err = goal - pos
            if self.phase == "approach" and np.linalg.norm(err) < 0.25:
                self._goto("align")
            elif self.phase == "align":
                settled = np.linalg.norm(err[:2]) < 0.04 and abs(err[2]) < 0.06 and np.linalg.norm(v) < 0.06
                if (settled and abs(wrap_angle(self.heading - yaw)) < 0.08) or self.phase_s > 10.0:
                    self.depth_offset = self.hover_m
                    self._goto("descend")
        elif self.phase == "descend":
            self.roll = self._roll_for(plan, yaw + self.q_arm[0])
            site = self.sim.grasp_point()
            err = site - plan.point
            # Lower only while the jaws are over the object (and not being pushed off it): descending
            # while displaced is how a jaw lands on the object's top and knocks it over.
            self._lowering = np.linalg.norm(err[:2]) < DESCEND_MAX_OFFSET_M and self.perturbation is None
            if self._lowering:
                self.depth_offset = max(0.0, self.depth_offset - self.descend_speed * self.dt)
            self._solve_arm(plan.point + [0.0, 0.0, self.depth_offset])
            if self.depth_offset <= 0.0:
                self.settle_s += self.dt
                still = (
                    np.linalg.norm(v) < 0.03
                    and np.max(np.abs(self.sim.joint_positions()[:3] - self.q_arm)) < 0.03
                )
                centred = still and np.linalg.norm(err[:2]) < 0.012 and abs(err[2]) < 0.015
                if centred or (self.settle_s > 3.0 and np.linalg.norm(err) < 0.025):
                    self.close_hold = pos.copy()  # hold where the jaws are right, not where the plan said
                    self._goto("close")
                elif self.settle_s > 3.0:
                    self._retry()
            elif self.phase_s > 15.0:
                self._retry()
            else:
                self.settle_s = 0.0
        elif self.phase == "close":
            self.jaws_open = False
            if self.phase_s > 1.2:
                if self._grasped():
                    self.lift_z = pos[2] + self.lift_m
                    self._goto("lift")
                else:
                    self._retry()
        elif self.phase == "lift":
            self.jaws_open = False
            if not self._grasped() and self.phase_s > 0.5:
                self._retry()
            elif pos[2] > self.lift_z - 0.1:
                self.hold_goal = self._relocation_goal()
                self._goto("relocate")
        elif self.phase == "relocate":
            self.jaws_open = False
            if not self._grasped():
                self._retry()
            elif self.release_at_goal and self.hold_goal is not None:
                obj_pos, _ = self.sim.body_pose(f"obj_{self.obj}")
                if np.linalg.norm((obj_pos - self.hold_goal)[:2]) < 0.15:
                    self._goto("release")
        elif self.phase == "backoff":
            self.jaws_open = True
            if np.linalg.norm(self.backoff_goal - pos) < 0.1 or self.phase_s > 4.0:
                self._goto("approach")
        elif self.phase == "release":
            self.jaws_open = True

    def _retry(self) -> None:
        """Open, back off up and away (clear of the object and what it lies on), then align again."""
        self.attempts += 1
        self.jaws_open, self.q_arm = True, READY_Q.copy()
        pos, R, _, _ = self._state
        self.backoff_goal = pos + np.array([0.0, 0.0, BACKOFF_UP_M]) - BACKOFF_BACK_M * R[:, 0] * [1, 1, 0]
        self._goto("backoff")

    def _solve_arm(self, target: np.ndarray) -> None:
        """Arm joints that put the grasp site on ``target``; the arm only trims the vehicle's residual error,
        so the solution stays within ``ARM_TRIM`` of the ready pose."""
        res = self.ik.solve(
            self.sim.data.qpos, target, q0=self.q_arm, iters=20, rest=READY_Q, rest_weight=IK_REST
        )
        self.q_arm = np.clip(res.q, READY_Q - ARM_TRIM, READY_Q + ARM_TRIM)

    def _roll_for(self, plan: GraspPlan, heading: float) -> float:
        """Wrist roll that turns the closing axis (body y at zero roll) onto one of the plan's directions."""
        body_y = yaw_rotation(heading)[:, 1]
        best, best_abs = 0.0, np.inf
        for d in plan.closing_dirs:
            ang = float(np.arctan2(np.cross(body_y, d)[2], np.dot(body_y, d)))
            for a in (ang, ang - np.pi, ang + np.pi):
                a = float(wrap_angle(a)) if abs(a) > np.pi else a
                if abs(a) < best_abs:
                    best, best_abs = a, abs(a)
        # The jaws point down: a positive roll about the forearm (+x of the wrist, world −z) turns the
        # closing axis clockwise seen from above.
        return -best

    # -- command -------------------------------------------------------------------------------------------
    def command(self, shift: GoalShift) -> np.ndarray:
        a = np.zeros(13, np.float32)
        lo, hi = self.sim.joint_lower, self.sim.joint_upper
        q = np.array([*self.q_arm, self.roll, hi[4] if self.jaws_open else lo[4]])
        a[:5] = self.sim.joint_targets_to_action(q)
        pos, R, _, _ = self._state
        plan_point = self._plan().point
        ph = self.phase
        heading = self.heading if self.heading is not None else yaw_of(R)
        if ph == "search":
            v, _ = self.goto_setpoints(self.search_hold, None, NO_SHIFT, face_goal_beyond=np.inf)
            a[5:] = self.thrusters(v, SEARCH_YAW_RATE)
            return a
        if ph in ("approach", "align", "descend", "close"):
            off = self.hover_m if ph in ("approach", "align") else self.depth_offset
            goal = self._vehicle_goal_for_site(plan_point + [0, 0, off], heading)
            if ph == "close" and self.close_hold is not None:
                goal = self.close_hold
            if ph == "approach":
                if np.linalg.norm((plan_point - pos)[:2]) > DESCEND_WITHIN_M:
                    goal = np.array([goal[0], goal[1], max(goal[2], pos[2])])  # over what lies around
                v, r = self.goto_setpoints(goal, heading, shift, cruise=self.cruise, face_goal_beyond=1.2)
            else:
                ff = None
                if ph == "descend" and self.depth_offset > 0.0 and self._lowering:
                    ff = np.array(
                        [0.0, 0.0, -self.descend_speed * min(1.0, self.depth_offset / 0.05)]
                    )  # no lag behind the lowering set-point
                v, r = self.goto_setpoints(
                    goal, heading, shift, cruise=0.25, face_goal_beyond=np.inf, k_pos=0.9, v_ff=ff
                )
        elif ph == "backoff":
            v, r = self.goto_setpoints(self.backoff_goal, heading, shift, cruise=0.3, face_goal_beyond=np.inf)
        elif ph == "lift":
            goal = np.array([pos[0], pos[1], self.lift_z])
            v, r = self.goto_setpoints(goal, heading, shift, cruise=0.3, face_goal_beyond=np.inf, vz_max=0.25)
        else:
            goal = self.hold_goal if self.hold_goal is not None else np.array([pos[0], pos[1], self.lift_z])
            if self.hold_goal is not None:
                goal = (
                    self._vehicle_goal_for_site(goal + [0, 0, 0.3], heading) if self.release_at_goal else goal
                )
            v, r = self.goto_setpoints(goal, None, shift, cruise=self.cruise * 0.8, face_goal_beyond=1.0)
        a[5:] = self.thrusters(v, r)
        return a

    def perturbable(self) -> bool:
        if self.phase == "descend":  # small pushes while the jaws are still well above the object
            return self.depth_offset > 0.15
        return self.phase in ("approach", "align", "backoff", "lift", "relocate")

    def perturbation_scale(self) -> float:
        return {"align": 0.3, "descend": 0.12, "lift": 0.3, "relocate": 0.6}.get(self.phase, 1.0)


class TransportExpert(GraspExpert):
    """Grasp, carry the object to the drop zone, release it over the zone."""

    release_at_goal = True


__all__ = ["NO_SHIFT", "GraspExpert", "GraspPlan", "TransportExpert", "grasp_plan_for"]
