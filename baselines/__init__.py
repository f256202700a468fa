"""Baselines on U0's registry and policy interface: OpenVLA, pi0.5, GR00T N1.5 (docs/baselines.md).

Importing this package registers every baseline's parts (``u0.registry.load_builtins`` does it).
"""

from baselines import groot_n15, openvla, pi05  # noqa: F401  (registration)
from baselines.groot_n15 import GrootN15Config, GrootN15Policy
from baselines.openvla import OpenVLAConfig, OpenVLAPolicy
from baselines.pi05 import Pi05Config, Pi05Policy

__all__ = ["GrootN15Config", "GrootN15Policy", "OpenVLAConfig", "OpenVLAPolicy", "Pi05Config", "Pi05Policy"]
