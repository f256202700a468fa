"""Sensor checks (no cameras): DVL altitude vs geometry and dropout, pressure depth, IMU, rates, layout."""

import numpy as np
import pytest

from usim.sensors import ACTION_FIELDS, STATE_DIM, STATE_FIELDS
from usim.sim import Simulator


@pytest.fixture(scope="module")
def sim():
    return Simulator("test_basin", robot="stereo")


def _zero(sim):
    return np.zeros(13)


def test_state_layout_is_the_authors():
    covered = sorted(i for s in STATE_FIELDS.values() for i in range(s.start, s.stop))
    assert covered == list(range(STATE_DIM)) == list(range(29))
    assert list(STATE_FIELDS) == [
        "joint_pos",
        "pwm",
        "joint_v",
        "dvl_v",
        "imu_av",
        "imu_la",
        "pressure",
        "dvl_h",
    ]
    assert ACTION_FIELDS == {"joint_pos": slice(0, 5), "pwm": slice(5, 13)}


@pytest.mark.parametrize("height", [0.6, 1.5, 3.0])
def test_dvl_altitude_equals_distance_to_floor(sim, height):
    floor = sim.scene.floor_z
    sim.reset(1)
    sim.set_robot_pose([-8.0, 8.0, floor + height], yaw=0.3)
    truth = sim.data.site_xpos[sim.sensors.dvl_site, 2] - floor
    alts = []
    for seed in range(20):  # mean over noise draws (σ = 5 mm)
        sim.sensors.reset(sim.data, np.random.default_rng(seed))
        assert sim.sensors.readings["dvl_valid"]
        alts.append(float(sim.sensors.readings["dvl_h"][0]))
    alt = float(np.mean(alts))
    print(f"vehicle {height} m above floor: DVL altitude {alt:.4f} m (mean of 20), geometric {truth:.4f} m")
    assert alt == pytest.approx(truth, abs=0.005)
    noiseless = float(sim.sensors.beam_ranges(sim.data).mean()) * sim.sensors.cos_beam
    assert noiseless == pytest.approx(truth, abs=1e-6)


def test_dvl_drops_out_below_min_range(sim):
    floor = sim.scene.floor_z
    sim.reset(1)
    sim.set_robot_pose([-8.0, 8.0, floor + 0.127 + 0.05])  # hull bottom 5 cm above the floor
    sim.sensors.reset(sim.data, np.random.default_rng(0))
    r = sim.sensors.readings
    print(f"DVL at {sim.sensors.beam_ranges(sim.data).round(3)} m beam ranges: valid={r['dvl_valid']}")
    assert not r["dvl_valid"] and r["dvl_h"][0] == 0.0 and np.all(r["dvl_v"] == 0.0)


def test_pressure_depth_and_imu_at_rest(sim):
    sim.reset(2)
    sim.set_robot_pose([0.0, 0.0, -3.0])
    for _ in range(10):
        sim.step(_zero(sim))
    s = sim.state_vector()
    depth_true = -sim.data.site_xpos[sim.sensors.pressure_site, 2]
    la = s[STATE_FIELDS["imu_la"]]
    print(
        f"pressure depth {s[STATE_FIELDS['pressure']][0]:.4f} m (true {depth_true:.4f}); accel {la.round(3)}"
    )
    assert s[STATE_FIELDS["pressure"]][0] == pytest.approx(depth_true, abs=0.01)
    assert la[2] == pytest.approx(9.81, abs=0.15) and np.all(np.abs(la[:2]) < 0.15)
    assert np.all(np.abs(s[STATE_FIELDS["imu_av"]]) < 0.02)


def test_sensors_run_at_their_own_rates(sim):
    sim.reset(3)
    sim.set_robot_pose([0.0, 0.0, -3.0])
    a = _zero(sim)
    a[5:] = sim.allocator.commands([0, 0, -40.0, 0, 0, 1.0])  # descend while turning
    seen = {"dvl_h": [], "pressure": [], "imu_av": []}
    for _ in range(20):
        sim.step(a)
        s = sim.state_vector()
        for k in seen:
            seen[k].append(tuple(s[STATE_FIELDS[k]]))
    distinct = {k: len(set(v)) for k, v in seen.items()}
    print(f"distinct values in 20 observations (2 s): {distinct}")
    # 5 Hz held in 10 Hz observations: the t = 0 sample, then one new value every 0.2 s
    assert distinct["dvl_h"] == 11 and distinct["pressure"] == 11
    assert distinct["imu_av"] == 20
    assert np.allclose(s[STATE_FIELDS["pwm"]], a[5:])


def test_dvl_drops_out_beyond_max_range():
    from usim.robot.params import RobotParams, SensorParams

    sim = Simulator("test_basin", robot=RobotParams(kind="stereo", sensors=SensorParams(dvl_max_range=1.0)))
    floor = sim.scene.floor_z
    for height, want in ((0.7, True), (3.0, False)):
        sim.set_robot_pose([-8.0, 8.0, floor + height])
        sim.sensors.reset(sim.data, np.random.default_rng(0))
        assert sim.sensors.readings["dvl_valid"] is want
