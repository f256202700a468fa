"""GR00T N1.5 as a policy: U0's model class with GR00T's config (no CAP, min-max raw state).

The parts -- Eagle 2.5 / tiny backbone, flow DiT, category-specific state MLP -- are built through the
registry exactly as U0 builds them (this class adds no module), so GR00T-tiny and U0-tiny-no-CAP have the
same parameter names and shapes: both pad the state to 64 before the state MLP (sin/cos: 58 -> 64, raw:
29 -> 64), so not even the padding changes a shape.
"""

from __future__ import annotations

from baselines.groot_n15.configuration_groot import GrootN15Config
from u0 import registry
from u0.policy import U0Policy
from u0.sensors.normalizer import Normalizer


@registry.register("policy", "groot_n15")
class GrootN15Policy(U0Policy):
    registry_name = "groot_n15"
    config_class = GrootN15Config
    control_mode = "chunk"  # infer every 1.6 s, execute the 16-step chunk open loop (REFERENCE §1)

    def __init__(self, config: GrootN15Config, normalizer: Normalizer):
        if config.head:
            raise ValueError("groot_n15 has no CAP head (policy.head must be null); CAP is U0's addition")
        if config.state_transform != "identity":
            raise ValueError("groot_n15 feeds the min-max normalised raw state (state_transform: identity)")
        super().__init__(config, normalizer)
