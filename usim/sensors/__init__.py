"""Vehicle sensors (IMU, DVL, pressure) at their own rates with noise, and the 29-d state vector."""

from usim.sensors.layout import ACTION_DIM, ACTION_FIELDS, STATE_DIM, STATE_FIELDS
from usim.sensors.suite import SensorSuite

__all__ = ["ACTION_DIM", "ACTION_FIELDS", "STATE_DIM", "STATE_FIELDS", "SensorSuite"]
