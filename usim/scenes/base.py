"""Scene base class and the scene registry.

A scene adds static geometry, textures and lights to the world spec before compile (``build``) — the same
world every time, so one compiled model serves every episode — and draws per-episode variety in
``randomize(sim, rng)`` (props, lights, water optics, current), returning an object with ``water``
(``usim.render.WaterParams``) and ``current`` (world m/s, (3,)) attributes that the simulator hands to the
renderer and to the physics. The water surface is z = 0.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import mujoco
import numpy as np

from usim.render.water import WaterParams

if TYPE_CHECKING:
    from usim.sim import Simulator


@dataclass
class SceneDraw:
    """Default per-episode draw: nominal water, the mean current."""

    water: WaterParams
    current: np.ndarray


# Camera clip planes in metres. MuJoCo stores them as fractions of ``model.stat.extent``, which depends on
# every body in the world (a locker 80 m down put the near plane at 5 cm), so ``set_clip_planes`` turns
# these absolute distances into those fractions after compile. 1 cm: the wrist camera sits ~5 cm from the
# jaws and must see an object between them; 1 km: beyond the largest world's diameter (the open sea,
# extent ~211 m), and the reverse-Z float depth buffer keeps depth exact to well under 1 mm near the jaws.
NEAR_CLIP_M = 0.01
FAR_CLIP_M = 1000.0


def set_clip_planes(
    model: mujoco.MjModel,
    near_m: float = NEAR_CLIP_M,
    far_m: float = FAR_CLIP_M,
    spec: mujoco.MjSpec | None = None,
) -> tuple[float, float]:
    """Make the cameras' near/far clip planes absolute distances (metres) whatever the world contains.

    Writes ``near_m / extent`` and ``far_m / extent`` into ``model.vis.map`` (and into ``spec.visual.map``
    when given, so recompiling the same spec keeps them). Call it after every compile: the extent is only
    known then. Returns the (near, far) MuJoCo will use, in metres."""
    near_m, far_m = float(near_m), float(far_m)
    if not (0.0 < near_m < far_m and np.isfinite(far_m)):
        raise ValueError(f"clip planes need 0 < near < far (finite), got near={near_m} far={far_m}")
    extent = float(model.stat.extent)
    if not extent > 0.0:
        raise ValueError(f"model extent must be > 0 to place the clip planes, got {extent}")
    model.vis.map.znear = near_m / extent
    model.vis.map.zfar = far_m / extent
    if spec is not None:
        spec.visual.map.znear = model.vis.map.znear
        spec.visual.map.zfar = model.vis.map.zfar
    return clip_planes(model)


def clip_planes(model: mujoco.MjModel) -> tuple[float, float]:
    """(near, far) clip distances in metres that MuJoCo renders ``model`` with (``znear/zfar × extent``)."""
    extent = float(model.stat.extent)
    return float(model.vis.map.znear) * extent, float(model.vis.map.zfar) * extent


def configure_visual(spec: mujoco.MjSpec, max_image: int = 640) -> None:
    """Visual defaults every world starts from (a scene may change them in ``build``): no shadows, a dim
    headlight, big enough offscreen. The clip planes set here are only the relative fallback for a bare
    ``spec.compile()``; the ``Simulator`` fixes them in metres after compile (``set_clip_planes`` with the
    scene's ``near_clip_m`` / ``far_clip_m``)."""
    v = spec.visual
    v.quality.shadowsize = 0
    v.map.znear = 0.0005
    v.map.zfar = 60.0
    v.global_.offwidth = max(v.global_.offwidth, max_image)
    v.global_.offheight = max(v.global_.offheight, max_image)
    v.headlight.ambient = [0.25, 0.25, 0.25]
    v.headlight.diffuse = [0.35, 0.35, 0.35]
    v.headlight.specular = [0.0, 0.0, 0.0]


class Scene(ABC):
    """Base of every scene. Subclasses set ``name`` and implement ``build``."""

    name: ClassVar[str] = ""
    water_kind: ClassVar[str] = "coastal"  # a Jerlov type of usim.render.WaterParams
    current_speed: ClassVar[float] = 0.0  # max mean current (m/s) a randomisation may draw
    current_gust_std: ClassVar[float] = 0.02  # m/s, slow random gusts on top of the mean
    current_gust_time_s: ClassVar[float] = 20.0
    floor_z: ClassVar[float] = -10.0
    surface_z: ClassVar[float] = 0.0
    bounds: ClassVar[tuple[tuple[float, float], tuple[float, float]]] = ((-15.0, 15.0), (-15.0, 15.0))
    near_clip_m: ClassVar[float] = NEAR_CLIP_M  # camera clip planes in metres (see ``set_clip_planes``)
    far_clip_m: ClassVar[float] = FAR_CLIP_M

    @abstractmethod
    def build(self, spec: mujoco.MjSpec, rng: np.random.Generator | None = None) -> None:
        """Add geometry, textures, materials and lights to ``spec`` (same result every call)."""

    def water(self) -> WaterParams:
        return WaterParams.jerlov(self.water_kind)

    def randomize(self, sim: Simulator, rng: np.random.Generator) -> Any:
        """Per-episode draw; the default keeps the nominal water and draws no current."""
        return SceneDraw(water=self.water(), current=np.zeros(3))

    def floor_height(self, x: float, y: float) -> float:
        return float(self.floor_z)


_SCENES: dict[str, type[Scene]] = {}


def register_scene(name: str | None = None):
    """Class decorator registering a scene under ``name`` (default: the class's ``name`` attribute)."""

    def deco(cls: type[Scene]) -> type[Scene]:
        key = name or getattr(cls, "name", "")
        if not key:
            raise ValueError(f"scene class {cls.__name__} has no name")
        if not (isinstance(cls, type) and issubclass(cls, Scene)):
            raise TypeError(f"@register_scene({key!r}) must decorate a Scene subclass, got {cls!r}")
        if key in _SCENES and _SCENES[key] is not cls:
            raise ValueError(f"scene {key!r} already registered by {_SCENES[key].__name__}")
        cls.name = key
        _SCENES[key] = cls
        return cls

    return deco


def _load_all() -> None:
    import usim.scenes  # noqa: F401  (imports every scene module of the package)


def get_scene(name: str) -> type[Scene]:
    """The scene class registered under ``name``; unknown names raise ``KeyError`` listing the valid ones."""
    _load_all()
    try:
        return _SCENES[name]
    except KeyError:
        raise KeyError(f"unknown scene {name!r}; registered scenes: {sorted(_SCENES)}") from None


def list_scenes() -> list[str]:
    _load_all()
    return sorted(_SCENES)
