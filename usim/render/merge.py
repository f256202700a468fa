"""Merge the look of many static primitive geoms into a few visual meshes (one per colour/material).

On the CPU rasteriser every geom is a draw call costing ~45 us per camera, whatever its size
(docs/usim_render.md: 100 cylinders as geoms cost 3.5x the CPU of the same triangles as one mesh). A scene
built from many static primitives (wreck ribs, rock piles, railings) therefore renders much faster when
their looks are merged. Physics is untouched: the original geoms keep their collision and are only
moved to a hidden geom group; the merged meshes are visual only (contype = conaffinity = 0).

Only geoms that never move may be merged: geoms of bodies welded to the world (no joint, not mocap)
whose pose the scene does not change after compiling. Textured geoms are left alone (primitive texture
mapping is not reproduced).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np

GEOM = mujoco.mjtGeom
MERGEABLE = tuple(
    int(t)
    for t in (
        GEOM.mjGEOM_BOX,
        GEOM.mjGEOM_SPHERE,
        GEOM.mjGEOM_ELLIPSOID,
        GEOM.mjGEOM_CYLINDER,
        GEOM.mjGEOM_CAPSULE,
    )
)
HIDDEN_GROUP = 3  # MjvOption shows groups 0-2 by default; mj_ray with geomgroup=None still sees group 3


@dataclass
class _Part:
    verts: np.ndarray  # (n, 3) local frame
    normals: np.ndarray  # (n, 3)
    faces: np.ndarray  # (m, 3) int


def _sphere(radii, slices: int, stacks: int, z_range=(0.0, np.pi), z_offset=0.0) -> _Part:
    """UV sphere (or a polar band of one) scaled per axis; normals are the ellipsoid's."""
    theta = np.linspace(z_range[0], z_range[1], stacks + 1)
    phi = np.linspace(0.0, 2 * np.pi, slices, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    unit = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1).reshape(-1, 3)
    r = np.asarray(radii, dtype=np.float64)
    verts = unit * r
    verts[:, 2] += z_offset
    normals = unit / r
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    faces = []
    for i in range(stacks):
        for j in range(slices):
            a, b = i * slices + j, i * slices + (j + 1) % slices
            c, d = a + slices, b + slices
            faces += [[a, c, b], [b, c, d]]
    return _Part(verts, normals, np.array(faces))


def _cylinder_side(radius: float, half: float, slices: int) -> _Part:
    phi = np.linspace(0.0, 2 * np.pi, slices, endpoint=False)
    ring = np.c_[np.cos(phi), np.sin(phi)]
    verts = np.r_[np.c_[radius * ring, np.full(slices, -half)], np.c_[radius * ring, np.full(slices, half)]]
    normals = np.r_[np.c_[ring, np.zeros(slices)], np.c_[ring, np.zeros(slices)]]
    faces = []
    for j in range(slices):
        k = (j + 1) % slices
        faces += [[j, k, slices + k], [j, slices + k, slices + j]]
    return _Part(verts, normals, np.array(faces))


def _disc(radius: float, z: float, up: bool, slices: int) -> _Part:
    phi = np.linspace(0.0, 2 * np.pi, slices, endpoint=False)
    verts = np.r_[[[0.0, 0.0, z]], np.c_[radius * np.cos(phi), radius * np.sin(phi), np.full(slices, z)]]
    normals = np.tile([0.0, 0.0, 1.0 if up else -1.0], (slices + 1, 1))
    faces = [
        [0, 1 + j, 1 + (j + 1) % slices] if up else [0, 1 + (j + 1) % slices, 1 + j] for j in range(slices)
    ]
    return _Part(verts, normals, np.array(faces))


def _box(size) -> _Part:
    hx, hy, hz = size
    verts, normals, faces = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u, v = np.eye(3)[(axis + 1) % 3], np.eye(3)[(axis + 2) % 3]
            base = len(verts)
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                verts.append((n + du * u + dv * v) * (hx, hy, hz))
                normals.append(n)
            quad = [[base, base + 1, base + 2], [base, base + 2, base + 3]]
            faces += quad if sign > 0 else [f[::-1] for f in quad]
    return _Part(np.array(verts), np.array(normals), np.array(faces))


def _concat(parts: list[_Part]) -> _Part:
    offsets = np.cumsum([0] + [len(p.verts) for p in parts[:-1]])
    return _Part(
        np.concatenate([p.verts for p in parts]),
        np.concatenate([p.normals for p in parts]),
        np.concatenate([p.faces + o for p, o in zip(parts, offsets)]),
    )


def primitive_mesh(geom_type: int, size, slices: int = 16, stacks: int = 8) -> _Part:
    """Triangles of a MuJoCo primitive in its own frame (outward faces, per-vertex normals)."""
    size = np.asarray(size, dtype=np.float64)
    geom_type = int(geom_type)
    if geom_type == GEOM.mjGEOM_BOX:
        return _box(size)
    if geom_type == GEOM.mjGEOM_SPHERE:
        return _sphere([size[0]] * 3, slices, stacks)
    if geom_type == GEOM.mjGEOM_ELLIPSOID:
        return _sphere(size, slices, stacks)
    if geom_type == GEOM.mjGEOM_CYLINDER:
        r, h = size[0], size[1]
        return _concat([_cylinder_side(r, h, slices), _disc(r, h, True, slices), _disc(r, -h, False, slices)])
    if geom_type == GEOM.mjGEOM_CAPSULE:
        r, h = size[0], size[1]
        half = max(2, stacks // 2)
        top = _sphere([r] * 3, slices, half, (0.0, np.pi / 2), z_offset=h)
        bottom = _sphere([r] * 3, slices, half, (np.pi / 2, np.pi), z_offset=-h)
        return _concat([_cylinder_side(r, h, slices), top, bottom])
    raise ValueError(
        f"geom type {geom_type} cannot be merged; mergeable types: {[t.name for t in MERGEABLE]}"
    )


def _fix_winding(part: _Part) -> _Part:
    """Orient every face so its geometric normal agrees with its vertices' normals (outward)."""
    v = part.verts[part.faces]
    face_n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    flip = np.einsum("ij,ij->i", face_n, part.normals[part.faces].sum(axis=1)) < 0
    faces = part.faces.copy()
    faces[flip] = faces[flip][:, ::-1]
    return _Part(part.verts, part.normals, faces)


def mergeable_geoms(model: mujoco.MjModel) -> list[int]:
    """Indices of visible, untextured primitive geoms on bodies welded to the world (not mocap)."""
    out = []
    for g in range(model.ngeom):
        body = model.geom_bodyid[g]
        if (
            model.geom_type[g] not in MERGEABLE
            or model.body_weldid[body] != 0
            or model.body_mocapid[body] >= 0
        ):
            continue
        if model.geom_group[g] > 2 or model.geom_rgba[g][3] <= 0:
            continue
        mat = model.geom_matid[g]
        if mat >= 0 and np.any(model.mat_texid[mat] >= 0):
            continue
        out.append(g)
    return out


def merge_static_geoms(
    spec: mujoco.MjSpec,
    geom_names: Iterable[str] | None = None,
    prefix: str = "merged_visual",
    slices: int = 16,
    stacks: int = 8,
    min_group_size: int = 2,
) -> list[str]:
    """Give many static primitive geoms of `spec` one merged visual mesh per (material, colour).

    geom_names: the geoms to merge (each must be mergeable: see `mergeable_geoms`); None merges every
    mergeable geom — only right when the scene moves none of them after compiling. Originals go to the
    hidden geom group 3 (they still collide and block `mj_ray`); groups smaller than `min_group_size`
    are left as they are. Returns the names of the added mesh geoms. Call it last in a scene's build.
    """
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    spec_geoms = list(spec.geoms)
    if len(spec_geoms) != model.ngeom:
        raise RuntimeError(f"spec has {len(spec_geoms)} geoms but the compiled model {model.ngeom}")
    allowed = set(mergeable_geoms(model))
    if geom_names is None:
        chosen = sorted(allowed)
    else:
        chosen = []
        for name in geom_names:
            gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
            if gid < 0:
                raise ValueError(f"unknown geom {name!r}")
            if gid not in allowed:
                raise ValueError(
                    f"geom {name!r} cannot be merged (needs a visible untextured box/sphere/ellipsoid/"
                    "cylinder/capsule on a body welded to the world)"
                )
            chosen.append(gid)
    groups: dict[tuple, list[int]] = defaultdict(list)
    for g in chosen:
        key = (int(model.geom_matid[g]), tuple(np.round(model.geom_rgba[g], 4)), int(model.geom_group[g]))
        groups[key].append(g)
    added = []
    for i, ((matid, rgba, group), members) in enumerate(sorted(groups.items())):
        if len(members) < min_group_size:
            continue
        parts = []
        for g in members:
            part = primitive_mesh(int(model.geom_type[g]), model.geom_size[g], slices, stacks)
            R = data.geom_xmat[g].reshape(3, 3)
            parts.append(_Part(part.verts @ R.T + data.geom_xpos[g], part.normals @ R.T, part.faces))
        merged = _fix_winding(_concat(parts))
        name = f"{prefix}_{i}"
        mesh = spec.add_mesh()
        mesh.name = name
        mesh.uservert = merged.verts.ravel().tolist()
        mesh.usernormal = merged.normals.ravel().tolist()
        mesh.userface = merged.faces.ravel().tolist()
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        geom = spec.worldbody.add_geom()
        geom.name = name
        geom.type = GEOM.mjGEOM_MESH
        geom.meshname = name
        geom.contype = 0
        geom.conaffinity = 0
        geom.group = group
        geom.rgba = list(rgba)
        if matid >= 0:
            geom.material = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_MATERIAL, matid)
        for g in members:
            spec_geoms[g].group = HIDDEN_GROUP
        added.append(name)
    return added
