"""One registry for every part of a policy, timm style: a part registers itself by name with a decorator.

Adding a backbone is a new file with ``@register("backbone", "my_vlm")`` plus one recipe line; nothing
else is edited. Kinds are fixed so that a typo in a kind is caught as early as a typo in a name.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

KINDS = ("backbone", "sensor_encoder", "action_expert", "head", "policy")

_REGISTRY: dict[str, dict[str, Callable[..., Any]]] = {kind: {} for kind in KINDS}

# Modules whose import registers the built-in parts. Imported lazily so that ``import u0.registry``
# stays cheap and free of cycles.
_BUILTIN_MODULES = (
    "u0.backbones",
    "u0.sensors",
    "u0.action",
    "u0.heads",
    "u0.policy",
)
# Plug-in packages (the baselines, a user's own VLA family) announce themselves through the package
# entry-point group ``u0.plugins`` (pyproject: ``[project.entry-points."u0.plugins"]``), so u0 never names
# a package built on top of it. They are imported only when a name is not found among the built-ins, or
# when the full list is asked for: their imports are heavy (timm, ...).
PLUGIN_GROUP = "u0.plugins"


def _plugin_modules() -> list[str]:
    from importlib.metadata import entry_points

    return [ep.value for ep in entry_points(group=PLUGIN_GROUP)]


_builtins_loaded = False
_late_loaded = False


def _check_kind(kind: str) -> None:
    if kind not in _REGISTRY:
        raise KeyError(f"unknown registry kind {kind!r}; valid kinds: {', '.join(KINDS)}")


def register(kind: str, name: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: register a class or factory under ``kind``/``name``."""
    _check_kind(kind)

    def deco(obj: Callable[..., Any]) -> Callable[..., Any]:
        existing = _REGISTRY[kind].get(name)
        if existing is not None and existing is not obj:
            raise KeyError(f"{kind} {name!r} is already registered by {existing.__module__}")
        _REGISTRY[kind][name] = obj
        return obj

    return deco


def _import_all(modules) -> None:
    """Import each module and, for a package, every module in it: a new part file registers itself
    without an edit of the package's ``__init__``."""
    import pkgutil

    for module in modules:
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as err:  # a part package not written yet must not break the rest
            if err.name != module:
                raise
            continue
        for info in pkgutil.iter_modules(getattr(mod, "__path__", [])):
            if not info.name.startswith("_"):
                importlib.import_module(f"{module}.{info.name}")


def load_builtins(include_late: bool = True) -> None:
    """Import the modules that register the built-in parts (idempotent).

    ``include_late=False`` skips the plug-in packages (entry points ``u0.plugins``, e.g. ``baselines``) so
    that building a U0 part does not pay for importing every baseline.
    """
    global _builtins_loaded, _late_loaded
    if not _builtins_loaded:
        _builtins_loaded = True
        _import_all(_BUILTIN_MODULES)
    if include_late and not _late_loaded:
        _late_loaded = True
        _import_all(_plugin_modules())


def available(kind: str) -> list[str]:
    """Registered names of one kind, sorted."""
    _check_kind(kind)
    load_builtins()
    return sorted(_REGISTRY[kind])


def get(kind: str, name: str) -> Callable[..., Any]:
    """The registered class/factory; unknown names raise a ``KeyError`` listing the valid ones."""
    _check_kind(kind)
    load_builtins(include_late=False)
    if name not in _REGISTRY[kind]:
        load_builtins()
    try:
        return _REGISTRY[kind][name]
    except KeyError:
        valid = ", ".join(sorted(_REGISTRY[kind])) or "(none registered)"
        raise KeyError(f"unknown {kind} {name!r}; registered {kind}s: {valid}") from None


def build(kind: str, name: str, /, **kwargs: Any) -> Any:
    """Build the part ``kind``/``name`` with ``kwargs``."""
    return get(kind, name)(**kwargs)
