"""FollowBoat: follow a boat moving on the open-sea surface, keeping it in view and close.

The boat (a mocap body of the open-sea scene) drives a smooth random course — speed 0.3–0.6 m/s, a
steady turn plus slow weaving — precomputed from the seed at reset, so the episode is deterministic and
the course never depends on when the task is asked. ``before_step`` (called by ``Simulator.step`` before
the physics of each control step) moves it to its course pose at the end of that step, so during the
step's physics, in the image rendered after it and for ``evaluate`` the boat is where the course says at
``sim.time``; ``reset`` leaves it at its t = 0 pose. The vehicle starts 3–5 m behind and below the boat,
facing it.

Success (the paper's rule): the boat has been in view (left or right camera, not occluded) and within the
safety distance for ``required_s`` cumulative seconds. Losing it for ``lost_timeout_s`` in a row fails.
CAP target: the boat's pose. ``metrics`` adds the mean distance to the boat (MTD).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import mujoco
import numpy as np

from usim.tasks._common import TrackTimer, UsimTask, heading_to, yaw_matrix
from usim.tasks.base import TaskStatus, register_task

if TYPE_CHECKING:
    from usim.sim import Simulator

COURSE_DT = 0.1  # s, resolution of the precomputed course (the control step)


class BoatCourse:
    """A smooth random boat course: ``pose(t) -> (x, y, yaw)``, piecewise-linear over a fine time grid.

    Yaw rate = a steady turn + slow weaving (two sines) + a homing term that turns the boat back once it is
    more than ``home_radius`` from the scene centre, so it never leaves the modelled sea."""

    home_radius = 25.0
    max_home_rate = 0.06  # rad/s

    def __init__(self, rng: np.random.Generator, start_xy, start_yaw: float, duration_s: float):
        n = int(np.ceil(duration_s / COURSE_DT)) + 2
        t = np.arange(n) * COURSE_DT
        speed0 = rng.uniform(0.3, 0.6)
        turn = rng.choice([-1.0, 1.0]) * rng.uniform(0.005, 0.025)  # rad/s: circle radius 12-120 m
        w1, w2 = rng.uniform(0.03, 0.08), rng.uniform(0.08, 0.15)
        a1, a2 = rng.uniform(0.1, 0.35), rng.uniform(0.02, 0.1)
        p1, p2 = rng.uniform(0, 2 * np.pi, size=2)
        weave_rate = a1 * w1 * np.cos(w1 * t + p1) + a2 * w2 * np.cos(w2 * t + p2)
        speed = speed0 * (1.0 + 0.2 * np.sin(rng.uniform(0.02, 0.06) * t + rng.uniform(0, 2 * np.pi)))
        x, y, yaw = np.zeros(n), np.zeros(n), np.zeros(n)
        x[0], y[0], yaw[0] = float(start_xy[0]), float(start_xy[1]), float(start_yaw)
        for k in range(n - 1):
            rate = turn + weave_rate[k]
            r = np.hypot(x[k], y[k])
            if r > self.home_radius:
                err = np.arctan2(-y[k], -x[k]) - yaw[k]
                err = (err + np.pi) % (2 * np.pi) - np.pi
                rate += float(
                    np.clip(0.1 * err * (r - self.home_radius), -self.max_home_rate, self.max_home_rate)
                )
            yaw[k + 1] = yaw[k] + rate * COURSE_DT
            x[k + 1] = x[k] + speed[k] * COURSE_DT * np.cos(yaw[k])
            y[k + 1] = y[k] + speed[k] * COURSE_DT * np.sin(yaw[k])
        self.t, self.x, self.y, self.yaw = t, x, y, yaw
        self.mean_speed = float(speed.mean())

    def pose(self, t: float) -> tuple[float, float, float]:
        t = float(np.clip(t, 0.0, self.t[-1]))
        return (
            float(np.interp(t, self.t, self.x)),
            float(np.interp(t, self.t, self.y)),
            float(np.interp(t, self.t, self.yaw)),
        )


@register_task("FollowBoat")
class FollowBoat(UsimTask):
    category = "tracking"
    scene = "open_sea"
    robot = "stereo"
    max_duration_s = 180.0
    success_radius_m = 6.0  # the safety distance: farther than this does not count as tracking
    safety_distance_m: ClassVar[float] = 6.0  # == success_radius_m, under the name experts look for
    required_s: ClassVar[float] = 30.0
    lost_timeout_s: ClassVar[float] = 20.0
    start_distance: ClassVar[tuple[float, float]] = (3.0, 5.0)
    start_depth: ClassVar[tuple[float, float]] = (1.5, 2.5)
    instructions = (
        "Follow the boat.",
        "Track the boat on the surface and stay close behind it.",
        "Keep following the moving boat above you.",
        "Stay with the boat and keep it in sight.",
        "Chase the boat while keeping a safe distance.",
    )

    def __init__(self) -> None:
        super().__init__()
        self.course: BoatCourse | None = None
        self.timer = TrackTimer(self.required_s, self.success_radius_m, self.lost_timeout_s)

    # -- the boat -------------------------------------------------------------------------------------
    def boat_point(self, t: float, scene) -> np.ndarray:
        """The boat's hull centre (below the waterline) at time ``t`` — what the vehicle tracks."""
        x, y, _ = self.course.pose(t)
        return np.array([x, y, scene.surface_z - 0.5 * scene.boat_draft])

    def move_boat(self, sim: Simulator, t: float) -> None:
        x, y, yaw = self.course.pose(t)
        sim.scene.set_boat(sim.model, sim.data, (x, y), yaw)

    def reset_episode(self, sim: Simulator, rng: np.random.Generator) -> None:
        scene = sim.scene
        start_xy = rng.uniform(-10.0, 10.0, size=2)
        start_yaw = rng.uniform(-np.pi, np.pi)
        self.course = BoatCourse(rng, start_xy, start_yaw, self.max_duration_s + 5.0)
        self.timer = TrackTimer(self.required_s, self.success_radius_m, self.lost_timeout_s)
        self.move_boat(sim, 0.0)
        mujoco.mj_forward(sim.model, sim.data)
        boat = self.boat_point(0.0, scene)

        def sample(rng):
            d = rng.uniform(*self.start_distance)
            b = start_yaw + np.pi + rng.uniform(-0.6, 0.6)
            pos = np.array(
                [boat[0] + d * np.cos(b), boat[1] + d * np.sin(b), -rng.uniform(*self.start_depth)]
            )
            return pos, heading_to(pos, boat) + rng.uniform(-0.2, 0.2)

        self.place_robot(sim, rng, sample, lambda _p: boat, ignore_body=scene.boat_body)

    def before_step(self, sim: Simulator) -> None:
        """Boat to where it is at the end of the coming control step (a mocap body holds still during the
        step's physics; a 0.1 s step moves it at most ~7 cm, so contacts see it within that)."""
        self.move_boat(sim, sim.time + sim.control_dt)

    def target_world(self, sim: Simulator) -> tuple[np.ndarray, np.ndarray]:
        _, _, yaw = self.course.pose(sim.time)
        return self.boat_point(sim.time, sim.scene), yaw_matrix(yaw)

    def boat_in_view(self, sim: Simulator, point: np.ndarray) -> bool:
        body = sim.scene.boat_body
        return any(sim.in_view(point, cam, ignore_body=body) for cam in sim.cameras)

    def judge(self, sim: Simulator) -> TaskStatus:
        t = sim.time
        boat = self.boat_point(t, sim.scene)
        dist = float(np.linalg.norm(sim.robot_pose()[0] - boat))
        # in_view projects with the cameras' current pose; the boat is judged where it is at time t.
        seen = self.boat_in_view(sim, boat)
        success, failure = self.timer.update(t, seen, dist)
        return TaskStatus(success=success, stage_success=self.timer.tracked_s > 0.0, failure=failure)

    def compute_shortest_path(self, sim: Simulator) -> float:
        """Tracking has no fixed goal; ℓ is the boat's own course length over the required time."""
        return self.course.mean_speed * self.required_s

    def metrics(self, sim: Simulator) -> dict[str, float]:
        out = super().metrics(sim)
        out.update(tracked_s=self.timer.tracked_s, mean_target_distance=self.timer.mean_distance)
        return out
