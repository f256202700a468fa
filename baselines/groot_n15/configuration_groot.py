"""GR00T N1.5 configuration: U0's stack without CAP, with GR00T's own data recipe.

Differences from U0 (REFERENCE §2, §3): the state is min-max normalised to [-1, 1] and used raw (U0 maps
it through sin/cos instead), no CAP head and no CAP loss. Shared with U0: the Eagle 2.5 backbone (LM cut at
layer 12), the 16-block flow-matching DiT, the per-embodiment state MLP, padding to 64-d state / 32-d
action with masks, chunk H = 16 executed open loop, K = 4 Euler steps.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from u0.policy import U0Config


@dataclass
class GrootN15Config(U0Config):
    state_transform: str = "identity"
    normalization: dict[str, str] = field(
        default_factory=lambda: {"observation.state": "min_max", "action": "min_max"}
    )
    head: dict[str, Any] | None = None

    def __post_init__(self):
        parent = getattr(super(), "__post_init__", None)
        if parent is not None:
            parent()
        # A recipe derived from U0's sets the CAP target's normaliser to null: GR00T has no target.
        self.normalization = {k: v for k, v in self.normalization.items() if v is not None}
