"""Action experts: each registers itself with ``@register("action_expert", name)``."""

from u0.action.flow_dit import FlowDiTConfig, FlowMatchingActionExpert

__all__ = ["FlowDiTConfig", "FlowMatchingActionExpert"]
