"""TestBasin: a flat 30 × 30 m basin floor at z = −6 m with a few landmarks — the scene of the core tests,
the demo and the ``GotoPoint-TestBasin`` task. Few geoms, clear water, no current by default."""

from __future__ import annotations

import mujoco
import numpy as np

from usim.scenes.base import Scene, register_scene

G = mujoco.mjtGeom


@register_scene("test_basin")
class TestBasin(Scene):
    water_kind = "I"
    floor_z = -6.0
    bounds = ((-12.0, 12.0), (-12.0, 12.0))
    current_gust_std = 0.0

    def build(self, spec: mujoco.MjSpec, rng: np.random.Generator | None = None) -> None:
        spec.add_texture(
            name="basin_grid",
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
            rgb1=[0.55, 0.52, 0.45],
            rgb2=[0.42, 0.40, 0.36],
            width=256,
            height=256,
        )
        mat = spec.add_material(name="basin_floor", texrepeat=[30, 30], reflectance=0.0)
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "basin_grid"
        wb = spec.worldbody
        wb.add_light(
            name="sun",
            type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
            pos=[0, 0, 5],
            dir=[0.3, 0.2, -1.0],
            diffuse=[0.7, 0.7, 0.7],
            ambient=[0.3, 0.3, 0.3],
            castshadow=False,
        )
        wb.add_geom(
            name="floor",
            type=G.mjGEOM_PLANE,
            size=[15, 15, 1.0],  # 3rd: grid spacing MuJoCo draws the plane with (0.1 m: 90 000 quads)
            pos=[0, 0, self.floor_z],
            material="basin_floor",
            friction=[1.0, 0.005, 0.0001],
        )
        for i, (x, y, rgba) in enumerate(
            [(4.0, 0.0, (0.9, 0.2, 0.1, 1)), (-3.0, 4.0, (0.1, 0.4, 0.9, 1)), (0.0, -5.0, (0.9, 0.8, 0.1, 1))]
        ):
            wb.add_geom(
                name=f"pillar_{i}",
                type=G.mjGEOM_CYLINDER,
                size=[0.15, 1.0],
                pos=[x, y, self.floor_z + 1.0],
                rgba=rgba,
            )
        wb.add_geom(
            name="block",
            type=G.mjGEOM_BOX,
            size=[0.5, 0.3, 0.25],
            pos=[2.0, 3.0, self.floor_z + 0.25],
            rgba=(0.5, 0.5, 0.55, 1),
        )
        wb.add_geom(
            name="rock",
            type=G.mjGEOM_ELLIPSOID,
            size=[0.6, 0.4, 0.3],
            pos=[-4.0, -2.0, self.floor_z],
            rgba=(0.35, 0.33, 0.3, 1),
        )
