"""OpenVLA (Prismatic VLM + Llama 2, actions as 256-bin tokens); registers ``backbone/prismatic*`` and
``policy/openvla``."""

from baselines.openvla.configuration_openvla import OpenVLAConfig, PrismaticConfig
from baselines.openvla.modeling_openvla import OpenVLAPolicy, PrismaticVLM
from baselines.openvla.processor_openvla import ActionTokenizer

__all__ = ["ActionTokenizer", "OpenVLAConfig", "OpenVLAPolicy", "PrismaticConfig", "PrismaticVLM"]
