"""The robot: BlueROV2 Heavy + Alpha-5-like arm or stereo pair. Parameters (``params``), MJCF generation
(``builder``), the T200 thruster model (``thrusters``) and thrust allocation (``allocation``)."""

from usim.robot.allocation import ThrustAllocator, wrench_to_commands
from usim.robot.params import ArmParams, CameraParams, HullParams, RobotParams, SensorParams, T200Params
from usim.robot.thrusters import command_to_pwm, command_to_thrust, pwm_to_command, thrust_to_command

__all__ = [
    "ArmParams",
    "CameraParams",
    "HullParams",
    "RobotParams",
    "SensorParams",
    "T200Params",
    "ThrustAllocator",
    "command_to_pwm",
    "command_to_thrust",
    "pwm_to_command",
    "thrust_to_command",
    "wrench_to_commands",
]
