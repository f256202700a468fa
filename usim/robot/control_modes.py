"""Vehicle control modes: what the eight thruster commands of an action mean.

``manual`` (the default, the paper's action): the commands go to the thrusters as they are.

``damped``: the commands are a pilot's, and the vehicle's flight controller (as ArduSub's, on board the
BlueROV2) adds velocity damping from its own DVL and gyro before allocation:
``u = allocate(wrench(u_pilot) - K ⊙ ν)``, with ``ν`` the body velocity and rates of the last observation's
state. Why: the experts' label is mostly velocity feedback (``M·k·(ν_des − ν)``), which a policy cannot
infer from one frame with the velocities hidden, and copies when they are shown (docs/study/levers.md).
With the feedback on board, what is left to learn is the feed-forward toward the target, and the
vehicle corrects its velocities at every control step, inside the policy's open-loop chunk.
"""

from __future__ import annotations

import numpy as np

from usim.robot.allocation import ThrustAllocator
from usim.sensors.layout import STATE_FIELDS

CONTROL_MODES = ("manual", "damped")


def expert_feedback_gains() -> np.ndarray:
    """(6,) damping per body axis (X Y Z in N·s/m, K M N in N·m·s/rad): the experts' own velocity-loop
    gains (``usim.experts.control``: M·k on surge, sway, heave and yaw, the levelling D on roll and pitch),
    so the damped vehicle under the relabelled expert commands is the expert again."""
    from usim.experts.control import VehicleModel, VelocityGains

    m, g = VehicleModel().inertia6, VelocityGains()
    k_lin = np.asarray(g.k_lin, float)
    return np.array([*(m[:3] * k_lin), g.k_att_d, g.k_att_d, m[5] * g.k_yaw])


def body_velocity(state: np.ndarray) -> np.ndarray:
    """(..., 6) [DVL velocity, gyro rates] from (..., 29) ``observation.state``: what the controller reads."""
    s = np.asarray(state, dtype=float)
    return np.concatenate([s[..., STATE_FIELDS["dvl_v"]], s[..., STATE_FIELDS["imu_av"]]], axis=-1)


class DampedControl:
    """The ``damped`` mode's flight controller and its inverse (to relabel recorded commands)."""

    def __init__(self, gains: np.ndarray | None = None, allocator: ThrustAllocator | None = None):
        self.gains = expert_feedback_gains() if gains is None else np.asarray(gains, float).reshape(6)
        self.allocator = allocator or ThrustAllocator()

    def apply(self, pilot: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Pilot commands (8,) -> thruster commands (8,), damping the state's velocities."""
        w = self.allocator.wrench(np.clip(pilot, -1.0, 1.0)) - self.gains * body_velocity(state)
        return self.allocator.commands(w)

    def pilot(self, commands: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Recorded thruster commands (8,) -> the pilot commands that ``apply`` turns into them (up to the
        null space and saturation)."""
        w = self.allocator.wrench(np.clip(commands, -1.0, 1.0)) + self.gains * body_velocity(state)
        return self.allocator.commands(w)
