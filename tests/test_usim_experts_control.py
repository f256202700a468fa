"""Unit tests of the expert building blocks (no simulator needed)."""

import mujoco
import numpy as np
import pytest

from usim.experts.allocation import make_allocator
from usim.experts.arm_ik import MujocoArmIK, planar_two_link
from usim.experts.control import PID, LOSGuidance, saturate_norm, wrap_angle, yaw_of, yaw_rotation
from usim.experts.noise import NoiseConfig, NoiseInjector
from usim.robot.allocation import ThrustAllocator


def test_pid_anti_windup_limits_integral_under_saturation():
    pid = PID(kp=1.0, ki=1.0, out_limit=1.0)
    for _ in range(1000):
        pid(10.0, 0.1)  # saturated the whole time
    assert pid.integral == 0.0
    out = pid(-0.5, 0.1)  # error reverses: the output reverses at once (no wound-up integral)
    assert out < 0


def test_pid_no_update_keeps_state():
    pid = PID(kp=1.0, ki=0.5)
    pid(1.0, 0.1)
    i = pid.integral
    pid(5.0, 0.1, update=False)
    assert pid.integral == i


def test_wrap_and_yaw():
    assert abs(wrap_angle(3 * np.pi) + np.pi) < 1e-9
    assert abs(yaw_of(yaw_rotation(1.2)) - 1.2) < 1e-9
    assert np.linalg.norm(saturate_norm(np.array([3.0, 4.0]), 1.0)) == 1.0


def test_los_advances_and_aims_ahead():
    los = LOSGuidance(lookahead=1.0, acceptance_radius=0.5)
    wps = np.array([[0.0, 0, 0], [10.0, 0, 0], [10.0, 10.0, 0]])
    idx, aim, cross = los.step(np.array([2.0, 1.0, 0.0]), wps, 1)
    assert idx == 1 and abs(aim[0] - 3.0) < 1e-6 and abs(aim[1]) < 1e-6 and abs(cross - 1.0) < 1e-6
    idx, aim, _ = los.step(np.array([10.2, 0.1, 0.0]), wps, 1)
    assert idx == 2 and aim[1] > 0.5


def test_allocation_directions():
    allocate, model = make_allocator(), ThrustAllocator()
    fwd = allocate(np.array([40.0, 0, 0, 0, 0, 0]))
    up = allocate(np.array([0, 0, 40.0, 0, 0, 0]))
    assert np.all(np.abs(fwd) <= 1) and np.all(np.abs(up) <= 1)
    # The commands reproduce the requested wrench through the simulator's own thruster model.
    np.testing.assert_allclose(model.wrench(fwd), [40.0, 0, 0, 0, 0, 0], atol=0.5)
    np.testing.assert_allclose(model.wrench(up), [0, 0, 40.0, 0, 0, 0], atol=0.5)
    assert np.all(np.abs(up[:4]) <= 0.05 + 1e-6) and np.all(np.abs(up[4:]) > 0.05)  # deadband: no thrust
    assert np.max(np.abs(allocate(np.array([1e6, 0, 0, 0, 0, 0])))) == pytest.approx(1.0)  # saturates


def test_planar_two_link_reaches():
    for r, z in [(0.2, -0.1), (0.1, 0.15), (-0.05, 0.2)]:
        q1, q2, ok = planar_two_link(r, z, 0.15, 0.13)
        x = 0.15 * np.cos(q1) + 0.13 * np.cos(q1 + q2)
        y = 0.15 * np.sin(q1) + 0.13 * np.sin(q1 + q2)
        assert ok and abs(x - r) < 1e-9 and abs(y - z) < 1e-9
    assert planar_two_link(1.0, 0.0, 0.15, 0.13)[2] is False


ARM_XML = """
<mujoco><compiler angle="radian"/><worldbody><body name="base" pos="0 0 1">
  <joint name="yaw" type="hinge" axis="0 0 1" range="-3 3"/><geom size="0.02"/>
  <body name="upper" pos="0 0 0"><joint name="shoulder" type="hinge" axis="0 1 0" range="-2 2"/>
    <geom type="capsule" fromto="0 0 0 0.15 0 0" size="0.01"/>
    <body name="fore" pos="0.15 0 0"><joint name="elbow" type="hinge" axis="0 1 0" range="-2.5 2.5"/>
      <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.01"/><site name="tool" pos="0.2 0 0"/>
    </body></body></body></worldbody></mujoco>
"""


def test_mujoco_arm_ik_solves_reachable_target():
    model = mujoco.MjModel.from_xml_string(ARM_XML)
    ik = MujocoArmIK(model, ["yaw", "shoulder", "elbow"], "tool")
    qpos = np.zeros(model.nq)
    target = np.array([0.1, 0.15, 0.85])
    res = ik.solve(qpos, target, q0=np.array([0.3, 0.3, -0.3]), iters=60)
    assert res.converged and res.error_m < 5e-3
    assert np.linalg.norm(ik.site_position(qpos, res.q) - target) < 5e-3


def test_noise_injector_is_seeded_and_respects_gaps():
    cfg = NoiseConfig(rate_per_s=1.0, min_gap_s=1.0)

    def run(seed):
        inj = NoiseInjector(cfg, seed=seed)
        return [None if (p := inj.step(True)) is None else p.kind for _ in range(400)]

    a, b = run(3), run(3)
    assert a == b and any(k is not None for k in a)
    assert all(k is None for k in a[:10])  # quiet start
    inj = NoiseInjector(cfg, seed=1, enabled=False)
    assert all(inj.step(True) is None for _ in range(100))


def test_unstick_climbs_only_when_blocked():
    from usim.experts.navigation import CLIMB_STEP_M, Unstick

    u = Unstick(after_s=1.0)
    climb = 0.0
    for _ in range(30):  # moving: never
        climb = u.update(climb, 0.5, 0.1)
    assert climb == 0.0
    for _ in range(12):  # blocked for 1.2 s: one climb step
        climb = u.update(climb, 0.0, 0.1)
    assert climb == CLIMB_STEP_M
