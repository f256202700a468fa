"""Auxiliary heads on the VL tokens: each registers itself with ``@register("head", name)``."""

from u0.heads.cap import CAPHead

__all__ = ["CAPHead"]
