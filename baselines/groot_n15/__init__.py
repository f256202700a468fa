"""GR00T N1.5 (U0's stack without CAP, GR00T's data recipe); registers ``policy/groot_n15``."""

from baselines.groot_n15.configuration_groot import GrootN15Config
from baselines.groot_n15.modeling_groot import GrootN15Policy

__all__ = ["GrootN15Config", "GrootN15Policy"]
