"""OpenVLA (Prismatic VLM + Llama 2, actions as 256-bin tokens); registers ``backbone/prismatic*`` and
``policy/openvla`` and ``policy/openvla_oft``."""

from baselines.openvla.configuration_openvla import OpenVLAConfig, OpenVLAOFTConfig, PrismaticConfig
from baselines.openvla.modeling_openvla import OpenVLAPolicy, PrismaticVLM
from baselines.openvla.modeling_openvla_oft import OpenVLAOFTPolicy, oft_attention_mask
from baselines.openvla.processor_openvla import ActionTokenizer

__all__ = [
    "ActionTokenizer",
    "OpenVLAConfig",
    "OpenVLAOFTConfig",
    "OpenVLAOFTPolicy",
    "OpenVLAPolicy",
    "PrismaticConfig",
    "PrismaticVLM",
    "oft_attention_mask",
]
