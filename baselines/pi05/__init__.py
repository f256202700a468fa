"""pi0.5 (PaliGemma prefix + Gemma action expert with shared attention, flow matching); registers
``backbone/paligemma*``, ``action_expert/gemma_expert*`` and ``policy/pi05``."""

from baselines.pi05.configuration_pi05 import GemmaExpertConfig, PaliGemmaConfig, Pi05Config
from baselines.pi05.modeling_pi05 import (
    GemmaActionExpert,
    PaliGemmaBackbone,
    Pi05Policy,
    block_attention_mask,
    joint_forward,
)

__all__ = [
    "GemmaActionExpert",
    "GemmaExpertConfig",
    "PaliGemmaBackbone",
    "PaliGemmaConfig",
    "Pi05Config",
    "Pi05Policy",
    "block_attention_mask",
    "joint_forward",
]
