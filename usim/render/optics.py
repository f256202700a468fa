"""Underwater image formation on top of a rendered RGB + depth pair (pure numpy, vectorised, float32).

Per channel k (REFERENCE §6, the revised Jaffe-McGlamery / Akkaynak-Treibitz simplification):

    I_k = J_k * E_k * T_k  +  B_k * S_k * (1 - T_k),      T_k = exp(-c_k * d)

J is the rendered colour (albedo under surface light), d the range along the pixel's ray (m), E the
illumination reaching the object (sunlight faded with the camera's depth, plus the vehicle lamps), B the
back-scatter colour and S the illumination of the water column (sunlight, plus lamp glare). Pixels
without geometry (depth at the far plane) see pure back-scatter B * S.
"""

from __future__ import annotations

import numpy as np

from usim.render.water import WaterParams

SKY_RANGE_M = 1.0e4  # range given to background pixels: T = 0 there, so they become pure back-scatter
_LAMP_MIN_RANGE_M = 0.25  # the lamp's inverse-square law is capped inside this range (finite lamp size)
_SNOW_RANGE_M = (0.15, 2.5)  # marine snow specks float this close to the camera


def pixel_rays(width: int, height: int, fovy_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(range_per_planar_depth, cos_off_axis) images for a pinhole camera with MuJoCo's fovy convention.

    MuJoCo's depth buffer holds depth along the optical axis; light travels along the ray, which is
    longer by 1/cos(angle off axis) = sqrt(1 + x^2 + y^2) at normalised image coordinates (x, y).
    """
    f = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2.0)
    x = (np.arange(width, dtype=np.float64) + 0.5 - 0.5 * width) / f
    y = (np.arange(height, dtype=np.float64) + 0.5 - 0.5 * height) / f
    ray = np.sqrt(1.0 + x[None, :] ** 2 + y[:, None] ** 2)
    return ray.astype(np.float32), (1.0 / ray).astype(np.float32)


def _lamp_cone(cos_off_axis: np.ndarray, cone_deg: float) -> np.ndarray:
    """Smooth spot profile: 1 inside 60% of the half-angle, 0 outside it, smoothstep in between."""
    cos_outer = np.cos(np.deg2rad(cone_deg))
    cos_inner = np.cos(np.deg2rad(0.6 * cone_deg))
    t = np.clip((cos_off_axis - cos_outer) / (cos_inner - cos_outer), 0.0, 1.0)
    return (t * t * (3.0 - 2.0 * t)).astype(np.float32)


def apply_underwater_optics(
    rgb_float: np.ndarray,
    depth_m: np.ndarray,
    water: WaterParams,
    camera_depth_m: float,
    rng: np.random.Generator | None = None,
    *,
    ray_factor: np.ndarray | None = None,
    cos_off_axis: np.ndarray | None = None,
    sky_mask: np.ndarray | None = None,
) -> np.ndarray:
    """Turn an in-air render into an underwater image.

    rgb_float: H x W x 3 in [0, 1] (float) or uint8 — the output has the same kind (float32 or uint8).
    depth_m: H x W metric depth (along the optical axis if `ray_factor` is given, else along the ray);
        non-finite values and `sky_mask` pixels count as background.
    camera_depth_m: the camera's depth below the surface (m, >= 0; z = 0 is the surface).
    rng: drives marine snow and sensor noise; None switches both off (output then fully deterministic).
    ray_factor / cos_off_axis: per-pixel geometry from `pixel_rays` (the renderer passes them); without
        them the depth is taken as the range and the lamp as uniform over the image.
    """
    as_uint8 = rgb_float.dtype == np.uint8
    if rgb_float.ndim != 3 or rgb_float.shape[2] != 3:
        raise ValueError(f"rgb must be H x W x 3, got shape {rgb_float.shape}")
    if depth_m.shape != rgb_float.shape[:2]:
        raise ValueError(f"depth shape {depth_m.shape} does not match image shape {rgb_float.shape[:2]}")
    J = rgb_float.astype(np.float32) * np.float32(1.0 / 255.0) if as_uint8 else rgb_float.astype(np.float32)

    d = depth_m.astype(np.float32, copy=True)
    if ray_factor is not None:
        d *= ray_factor
    background = ~np.isfinite(d)
    if sky_mask is not None:
        background |= sky_mask
    d[background] = SKY_RANGE_M
    np.maximum(d, 0.0, out=d)

    c = water.c
    cd = d[..., None] * c  # H x W x 3
    T = np.exp(-cd)
    sun = water.sunlight(camera_depth_m)  # (3,) light on objects and on the water column
    E = np.broadcast_to(sun, J.shape)
    S = np.broadcast_to(sun, J.shape)
    if water.light_on and water.light_strength > 0:
        cone = (
            np.ones(d.shape, np.float32)
            if cos_off_axis is None
            else _lamp_cone(cos_off_axis, water.light_cone_deg)
        )
        reach = cone / np.maximum(d, _LAMP_MIN_RANGE_M) ** 2  # inverse-square spot, H x W
        lamp = np.float32(water.light_strength) * reach[..., None] * T  # lamp light attenuates going out
        E = E + lamp
        if water.light_backscatter > 0:
            # glare: the lit water column in front of the lamp, saturating within a few attenuation lengths
            S = S + np.float32(water.light_strength * water.light_backscatter) * cone[..., None]
    B = np.asarray(water.backscatter, dtype=np.float32)
    out = J * E * T + (B * S) * (1.0 - T)

    if rng is not None:
        if water.marine_snow > 0:
            _add_marine_snow(out, d, water, sun, rng, cos_off_axis)
        if water.noise_std > 0:
            out += np.float32(water.noise_std) * rng.standard_normal(out.shape, dtype=np.float32)
    np.clip(out, 0.0, 1.0, out=out)
    if as_uint8:
        return (out * 255.0 + 0.5).astype(np.uint8)
    return out


def _add_marine_snow(
    out: np.ndarray,
    d: np.ndarray,
    water: WaterParams,
    sun: np.ndarray,
    rng: np.random.Generator,
    cos_off_axis: np.ndarray | None,
) -> None:
    """Small bright particles between the camera and the scene (in place; deterministic given rng)."""
    h, w = d.shape
    n = int(rng.poisson(water.marine_snow * h * w / 1000.0))
    if n == 0:
        return
    rows = rng.integers(0, h, n)
    cols = rng.integers(0, w, n)
    rng_m = rng.uniform(*_SNOW_RANGE_M, n).astype(np.float32)
    alpha = rng.uniform(0.35, 0.9, n).astype(np.float32)
    # near specks cover 2x2 pixels at 128^2 (more at larger images), far ones one pixel
    size = np.where(rng_m < 0.5, max(1, round(2 * h / 128)), max(1, round(h / 128)))
    c = water.c
    light = np.broadcast_to(sun, (n, 3)).copy()
    if water.light_on and water.light_strength > 0:
        cone = 1.0 if cos_off_axis is None else _lamp_cone(cos_off_axis[rows, cols], water.light_cone_deg)
        light += (water.light_strength * cone / np.maximum(rng_m, _LAMP_MIN_RANGE_M) ** 2)[:, None]
    t = np.exp(-rng_m[:, None] * c)
    colour = 0.9 * light * t + np.asarray(water.backscatter, np.float32) * (1.0 - t)
    for dy in range(int(size.max())):
        for dx in range(int(size.max())):
            keep = size > max(dy, dx)
            r = np.minimum(rows[keep] + dy, h - 1)
            q = np.minimum(cols[keep] + dx, w - 1)
            visible = rng_m[keep] < d[r, q]  # a speck behind an object is hidden by it
            r, q = r[visible], q[visible]
            a = alpha[keep][visible][:, None]
            out[r, q] = (1.0 - a) * out[r, q] + a * colour[keep][visible]
