"""The authors' state and action layouts (REFERENCE §2), as slices so code names fields, never indices.

State units: joint angles rad (jaws: per-side opening m), ``pwm`` = the normalised thruster commands
u ∈ [−1, 1] in force (PWM = 1500 + 400·u µs), joint velocities rad/s (m/s), ``dvl_v`` m/s body frame
(0 while the DVL has no bottom lock), ``imu_av`` rad/s body frame, ``imu_la`` m/s² specific force in the
body frame (includes gravity: +9.81 on z at rest, as a real accelerometer reads), ``pressure`` the depth in
metres the pressure sensor gives (gauge pressure / ρg, ≥ 0), ``dvl_h`` altitude m (0 without bottom lock).
"""

from __future__ import annotations

STATE_FIELDS: dict[str, slice] = {
    "joint_pos": slice(0, 5),
    "pwm": slice(5, 13),
    "joint_v": slice(13, 18),
    "dvl_v": slice(18, 21),
    "imu_av": slice(21, 24),
    "imu_la": slice(24, 27),
    "pressure": slice(27, 28),
    "dvl_h": slice(28, 29),
}
STATE_DIM = 29

ACTION_FIELDS: dict[str, slice] = {"joint_pos": slice(0, 5), "pwm": slice(5, 13)}
ACTION_DIM = 13
N_JOINTS = 5
N_THRUSTERS = 8
