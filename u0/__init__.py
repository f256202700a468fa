"""U0: the underwater VLA (GR00T N1.5 base + CAP head) and the parts every baseline reuses.

``from u0 import U0Policy, load_policy, BasePolicy``. Imports are lazy so ``import u0.registry`` (and the
dataset tools) stay light.
"""

from __future__ import annotations

__all__ = ["U0Policy", "U0Config", "BasePolicy", "load_policy"]


def __getattr__(name: str):
    if name in ("U0Policy", "U0Config"):
        from u0 import policy

        return getattr(policy, name)
    if name in ("BasePolicy", "load_policy"):
        from u0 import policy_base

        return getattr(policy_base, name)
    raise AttributeError(f"module 'u0' has no attribute {name!r}")
