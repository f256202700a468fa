"""Backbones: each module registers itself with ``@register("backbone", name)`` on import."""

from u0.backbones import eagle, hf_vlm  # noqa: F401  (registration)
from u0.backbones.base import Backbone, BackboneOutput

__all__ = ["Backbone", "BackboneOutput"]
