"""Arm checks: joints reach their limits at bounded speed; the jaws hold a 5 cm cube during a surge."""

import mujoco
import numpy as np
import pytest

from usim.objects import OBJECTS, add_object
from usim.robot.frames import mat_to_quat
from usim.sim import Simulator
from usim.tasks.base import Task, TaskStatus


class _CubeTask(Task):
    category, scene, robot = "grasping", "test_basin", "arm"
    instructions = ("hold the cube",)
    max_duration_s = 30.0

    def build(self, spec, rng):
        body = spec.worldbody.add_body(name="cube", pos=[5.0, 5.0, -5.9])
        body.add_freejoint()
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.025] * 3,
            density=1300.0,
            rgba=[0.9, 0.1, 0.1, 1],
            friction=[1.0, 0.02, 0.001],
            condim=4,
        )
        body.gravcomp = 1000.0 / 1300.0  # water carries 77 % of its weight, as usim.objects does
        for i, name in enumerate(OBJECTS):  # the task objects, parked on the floor
            add_object(spec, name, pos=(6.0 + i, 8.0, -5.8))

    def reset(self, sim, rng):
        sim.set_robot_pose([-9.0, -8.0, -3.0], yaw=0.0)

    def target_world(self, sim):
        return sim.body_pose("cube")

    def evaluate(self, sim):
        return TaskStatus(success=sim.grasped("cube"))


@pytest.fixture(scope="module")
def sim():
    return Simulator("test_basin", task=_CubeTask())


def test_arm_reaches_its_joint_limits(sim):
    lo, hi, vmax = sim.joint_lower, sim.joint_upper, sim.joint_speed
    for target in (-1.0, 1.0):
        sim.reset(0)
        a = np.zeros(13)
        a[:5] = target
        peak = np.zeros(5)
        for _ in range(80):
            sim.step(a)
            peak = np.maximum(peak, np.abs(sim.joint_velocities()))
        q = sim.joint_positions()
        want = lo if target < 0 else hi
        print(f"command {target:+.0f}: q = {q.round(3)} (limits {want.round(3)}), peak speed {peak.round(2)}")
        assert np.allclose(q, want, atol=0.03)
        assert np.all(peak <= vmax * 1.3)


def test_jaws_hold_a_5cm_cube_while_surging(sim):
    sim.reset(0)
    q = np.array([0.0, 0.6, 0.9, 0.0, 0.03])
    sim.set_joint_positions(q)
    p, R = sim.site_pose("grasp")
    sim.set_body_pose("cube", p, mat_to_quat(R))
    a = np.zeros(13)
    a[:5] = sim.joint_targets_to_action(q)
    a[4] = -1.0  # close the jaws
    for _ in range(15):
        sim.step(a)
    assert sim.grasped("cube")
    a[5:] = sim.allocator.commands([1e4, 0, 0, 0, 0, 0])
    worst = 0.0
    for _ in range(60):
        sim.step(a)
        worst = max(worst, float(np.linalg.norm(sim.body_pose("cube")[0] - sim.grasp_point())))
    speed = sim.robot_velocity()[0][0]
    print(
        f"after 6 s of full surge ({speed:.2f} m/s): grasped={sim.grasped('cube')}, cube offset from the jaw "
        f"centre at most {worst * 100:.2f} cm, jaw opening {sim.joint_positions()[4] * 1000:.1f} mm/side"
    )
    assert speed > 0.6
    assert sim.grasped("cube") and worst < 0.03


_TURNS = [
    np.eye(3),
    np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]]),
    np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]]),
]


@pytest.mark.parametrize("name", list(OBJECTS))
def test_jaws_hold_each_task_object_while_surging_and_turning(sim, name):
    obj = OBJECTS[name]
    q = np.array([0.0, 0.6, 0.9, 0.0, obj.grasp_width / 2 + 0.003])  # jaws just open around it
    a = np.zeros(13)
    a[:5] = sim.joint_targets_to_action(q)
    a[4] = -1.0
    for turn in _TURNS:  # the first orientation the jaws close on
        sim.reset(0)
        sim.set_joint_positions(q)
        p, R = sim.site_pose("grasp")
        sim.set_body_pose(obj.body_name, p, mat_to_quat(R @ turn))
        for _ in range(10):
            sim.step(a)
        if sim.failure is None and sim.grasped(obj.body_name):
            break
    assert sim.grasped(obj.body_name), f"jaws never closed on {name}"
    start = sim.body_pose(obj.body_name)[0] - sim.grasp_point()
    a[5:] = sim.allocator.commands([1e4, 0, 0, 0, 0, 3.0])
    drift = 0.0
    for _ in range(50):
        sim.step(a)
        drift = max(drift, float(np.linalg.norm(sim.body_pose(obj.body_name)[0] - sim.grasp_point() - start)))
    print(
        f"{name}: held={sim.grasped(name=obj.body_name)} after 5 s surge + yaw, slip {drift * 100:.2f} cm, "
        f"jaws {sim.joint_positions()[4] * 1000:.1f} mm/side"
    )
    assert sim.failure is None and sim.grasped(obj.body_name) and drift < 0.02


def test_stereo_robot_ignores_joint_actions():
    sim = Simulator("test_basin", robot="stereo")
    a = np.zeros(13)
    a[:5] = 1.0
    sim.step(a)
    s = sim.state_vector()
    assert np.all(s[:5] == 0) and np.all(s[13:18] == 0)
    assert sim.cameras == ("left", "right")
