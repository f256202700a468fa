"""Scenes: the ``Scene`` base class, the registry, and every scene module of this package (imported here so
``get_scene``/``list_scenes`` see them; a new scene only needs a module next to this file)."""

import importlib
import pkgutil

from usim.scenes.base import Scene, SceneDraw, configure_visual, get_scene, list_scenes, register_scene

__all__ = ["Scene", "SceneDraw", "configure_visual", "get_scene", "list_scenes", "register_scene"]

for _m in pkgutil.iter_modules(__path__):
    if _m.name != "base" and not _m.name.startswith("_"):
        importlib.import_module(f"{__name__}.{_m.name}")
