"""GotoPoint-TestBasin: swim to a marked point in the test basin (navigation, stereo robot).

The goal is a visible orange buoy-like marker (a mocap body, visual only), placed 3–6 m ahead within ±23°
of the start heading and re-drawn until both stereo cameras see it unoccluded at the start (DESIGN:
solvable from what the policy sees). Success: the vehicle's centre within 0.5 m of the marker centre.
"""

from __future__ import annotations

import mujoco
import numpy as np

from usim.tasks.base import Task, TaskStatus, register_task

GOAL_BODY = "goal_marker"


@register_task("GotoPoint-TestBasin")
class GotoPointTestBasin(Task):
    category = "navigation"
    scene = "test_basin"
    robot = "stereo"
    instructions = (
        "Go to the orange marker.",
        "Swim over to the orange ball.",
        "Navigate to the orange buoy in front of you.",
        "Move the robot to the orange marker and stop there.",
    )
    max_duration_s = 60.0
    success_radius_m = 0.5

    def build(self, spec: mujoco.MjSpec, rng: np.random.Generator) -> None:
        body = spec.worldbody.add_body(name=GOAL_BODY, mocap=True, pos=[3.0, 0.0, -3.0])
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[0.15],
            rgba=[1.0, 0.45, 0.05, 1.0],
            contype=0,
            conaffinity=0,
        )

    def reset(self, sim, rng: np.random.Generator) -> None:
        floor = sim.scene.floor_z
        start = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(floor + 1.5, floor + 3.5)])
        yaw = rng.uniform(-np.pi, np.pi)
        sim.set_robot_pose(start, yaw=yaw)
        for _ in range(50):  # the marker must be visible (not behind a pillar) from the start
            dist, bearing = rng.uniform(3.0, 6.0), yaw + rng.uniform(-0.4, 0.4)
            goal = start + np.array([dist * np.cos(bearing), dist * np.sin(bearing), rng.uniform(-0.8, 0.8)])
            goal[2] = np.clip(goal[2], floor + 1.0, -1.0)
            sim.set_body_pose(GOAL_BODY, goal)
            if sim.in_view(goal, "left", ignore_body=GOAL_BODY) and sim.in_view(
                goal, "right", ignore_body=GOAL_BODY
            ):
                break

    def target_world(self, sim) -> tuple[np.ndarray, np.ndarray]:
        pos, _ = sim.body_pose(GOAL_BODY)
        return pos, np.eye(3)

    def evaluate(self, sim) -> TaskStatus:
        return TaskStatus(success=self.distance_to_target(sim) <= self.success_radius_m)
