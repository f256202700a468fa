"""Merge the look of many static primitive geoms into a few visual meshes (one per colour/material).

On the CPU rasteriser every geom is a draw call costing ~45 us per camera, whatever its size
(docs/usim_render.md: 100 cylinders as geoms cost 3.5x the CPU of the same triangles as one mesh). A scene
built from many static primitives (wreck ribs, rock piles, railings) therefore renders much faster when
their looks are merged. Physics is untouched: the original geoms keep their collision and are only
moved to a hidden geom group; the merged meshes are visual only (contype = conaffinity = 0).

Two ways: `merge_static_geoms` merges across bodies into world-frame meshes, so only geoms that never
move qualify (bodies welded to the world whose pose nothing changes after compiling), and it leaves
textured geoms alone. `merge_body_geoms` merges within each body into a mesh attached to that body, so
it suits props moved per episode and mocap bodies too, and it merges textured geoms (the meshes carry
texture coordinates laid out like MuJoCo's primitive mapping: per box face, around cylinders, over
longitude/latitude on spheres; close, not identical).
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
    uv: np.ndarray | None = None  # (n, 2) texture coordinates (MuJoCo multiplies them by texrepeat)


def _grid_faces(rows: int, cols: int) -> np.ndarray:
    """Two triangles per cell of a (rows + 1) x (cols + 1) vertex grid stored row by row."""
    i, j = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    a = (i * (cols + 1) + j).ravel()
    b, c = a + 1, a + cols + 1
    d = c + 1
    return np.concatenate([np.c_[a, c, b], np.c_[b, c, d]])


def _sphere(radii, slices: int, stacks: int, z_range=(0.0, np.pi), z_offset=0.0) -> _Part:
    """UV sphere (or a polar band of one) scaled per axis; normals are the ellipsoid's. The seam column
    is duplicated so texture coordinates run 0..1 around it without a jump."""
    theta = np.linspace(z_range[0], z_range[1], stacks + 1)
    phi = np.linspace(0.0, 2 * np.pi, slices + 1)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    unit = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1).reshape(-1, 3)
    r = np.asarray(radii, dtype=np.float64)
    verts = unit * r
    verts[:, 2] += z_offset
    normals = unit / r
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    uv = np.c_[p.ravel() / (2 * np.pi), 1.0 - t.ravel() / np.pi]
    return _Part(verts, normals, _grid_faces(stacks, slices), uv)


def _cylinder_side(radius: float, half: float, slices: int) -> _Part:
    phi = np.linspace(0.0, 2 * np.pi, slices + 1)
    ring = np.c_[np.cos(phi), np.sin(phi)]
    verts = np.r_[
        np.c_[radius * ring, np.full(slices + 1, -half)], np.c_[radius * ring, np.full(slices + 1, half)]
    ]
    normals = np.r_[np.c_[ring, np.zeros(slices + 1)], np.c_[ring, np.zeros(slices + 1)]]
    u = phi / (2 * np.pi)
    uv = np.r_[np.c_[u, np.zeros(slices + 1)], np.c_[u, np.ones(slices + 1)]]
    return _Part(verts, normals, _grid_faces(1, slices)[:, ::-1], uv)  # rows run upwards: flip to outward


def _disc(radius: float, z: float, up: bool, slices: int) -> _Part:
    phi = np.linspace(0.0, 2 * np.pi, slices, endpoint=False)
    verts = np.r_[[[0.0, 0.0, z]], np.c_[radius * np.cos(phi), radius * np.sin(phi), np.full(slices, z)]]
    normals = np.tile([0.0, 0.0, 1.0 if up else -1.0], (slices + 1, 1))
    faces = [
        [0, 1 + j, 1 + (j + 1) % slices] if up else [0, 1 + (j + 1) % slices, 1 + j] for j in range(slices)
    ]
    uv = 0.5 + 0.5 * verts[:, :2] / radius
    return _Part(verts, normals, np.array(faces), uv)


def _box(size, uniform: bool = False) -> _Part:
    hx, hy, hz = size
    half = np.asarray(size, dtype=np.float64)
    verts, normals, faces, uv = [], [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u, v = np.eye(3)[(axis + 1) % 3], np.eye(3)[(axis + 2) % 3]
            base = len(verts)
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                verts.append((n + du * u + dv * v) * (hx, hy, hz))
                normals.append(n)
                su, sv = (half[(axis + 1) % 3], half[(axis + 2) % 3]) if uniform else (1.0, 1.0)
                uv.append((su * (0.5 + 0.5 * du), sv * (0.5 + 0.5 * dv)))
            quad = [[base, base + 1, base + 2], [base, base + 2, base + 3]]
            faces += quad if sign > 0 else [f[::-1] for f in quad]
    return _Part(np.array(verts), np.array(normals), np.array(faces), np.array(uv, dtype=np.float64))


def _concat(parts: list[_Part]) -> _Part:
    offsets = np.cumsum([0] + [len(p.verts) for p in parts[:-1]])
    uv = None
    if all(p.uv is not None for p in parts):
        uv = np.concatenate([p.uv for p in parts])
    return _Part(
        np.concatenate([p.verts for p in parts]),
        np.concatenate([p.normals for p in parts]),
        np.concatenate([p.faces + o for p, o in zip(parts, offsets)]),
        uv,
    )


def primitive_mesh(geom_type: int, size, slices: int = 16, stacks: int = 8, uniform: bool = False) -> _Part:
    """Triangles of a MuJoCo primitive in its own frame (outward faces, per-vertex normals, UVs).

    UVs span 0..1 over each face (box), around and along (cylinder, capsule) or over longitude and
    latitude (sphere, ellipsoid); MuJoCo multiplies them by the material's texrepeat. ``uniform``
    (a ``texuniform`` material) makes them metric instead, one unit per 2 m as MuJoCo maps a uniform
    texture on a box."""
    size = np.asarray(size, dtype=np.float64)
    geom_type = int(geom_type)
    if geom_type == GEOM.mjGEOM_BOX:
        return _box(size, uniform)
    if geom_type in (GEOM.mjGEOM_SPHERE, GEOM.mjGEOM_ELLIPSOID):
        radii = [size[0]] * 3 if geom_type == GEOM.mjGEOM_SPHERE else size
        part = _sphere(radii, slices, stacks)
        scale = (np.pi * max(radii[0], radii[1]), 0.5 * np.pi * radii[2])
    elif geom_type == GEOM.mjGEOM_CYLINDER:
        r, h = size[0], size[1]
        part = _concat([_cylinder_side(r, h, slices), _disc(r, h, True, slices), _disc(r, -h, False, slices)])
        scale = (np.pi * r, h)
    elif geom_type == GEOM.mjGEOM_CAPSULE:
        r, h = size[0], size[1]
        half = max(2, stacks // 2)
        top = _sphere([r] * 3, slices, half, (0.0, np.pi / 2), z_offset=h)
        bottom = _sphere([r] * 3, slices, half, (np.pi / 2, np.pi), z_offset=-h)
        part = _concat([_cylinder_side(r, h, slices), top, bottom])
        scale = (np.pi * r, h + r)
    else:
        raise ValueError(
            f"geom type {geom_type} cannot be merged; mergeable types: {[GEOM(t).name for t in MERGEABLE]}"
        )
    if uniform:
        part.uv = part.uv * np.asarray(scale)
    return part


def _fix_winding(part: _Part) -> _Part:
    """Orient every face so its geometric normal agrees with its vertices' normals (outward)."""
    v = part.verts[part.faces]
    face_n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    flip = np.einsum("ij,ij->i", face_n, part.normals[part.faces].sum(axis=1)) < 0
    faces = part.faces.copy()
    faces[flip] = faces[flip][:, ::-1]
    return _Part(part.verts, part.normals, faces, part.uv)


def _textured(model: mujoco.MjModel, g: int) -> bool:
    mat = model.geom_matid[g]
    return bool(mat >= 0 and np.any(model.mat_texid[mat] >= 0))


def _visible_primitive(model: mujoco.MjModel, g: int) -> bool:
    return bool(model.geom_type[g] in MERGEABLE and model.geom_group[g] <= 2 and model.geom_rgba[g][3] > 0)


def mergeable_geoms(model: mujoco.MjModel) -> list[int]:
    """Indices of visible, untextured primitive geoms on bodies welded to the world (not mocap)."""
    out = []
    for g in range(model.ngeom):
        body = model.geom_bodyid[g]
        if not _visible_primitive(model, g) or model.body_weldid[body] != 0 or model.body_mocapid[body] >= 0:
            continue
        if _textured(model, g):
            continue
        out.append(g)
    return out


def _add_mesh_geom(
    spec: mujoco.MjSpec,
    model: mujoco.MjModel,
    body: mujoco.MjsBody,
    name: str,
    part: _Part,
    matid: int,
    rgba,
    group: int,
) -> None:
    """A visual-only mesh geom of ``part`` (in ``body``'s frame) with the members' material and colour."""
    mesh = spec.add_mesh()
    mesh.name = name
    mesh.uservert = part.verts.ravel().tolist()
    mesh.usernormal = part.normals.ravel().tolist()
    mesh.userface = part.faces.ravel().tolist()
    if part.uv is not None and matid >= 0 and np.any(model.mat_texid[matid] >= 0):
        mesh.usertexcoord = part.uv.ravel().tolist()
    mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
    geom = body.add_geom()
    geom.name = name
    geom.type = GEOM.mjGEOM_MESH
    geom.meshname = name
    geom.contype = 0
    geom.conaffinity = 0
    geom.density = 0.0  # looks only: the body's mass and inertia stay those of the originals
    geom.group = group
    geom.rgba = list(rgba)
    if matid >= 0:
        geom.material = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_MATERIAL, matid)


def _group_key(model: mujoco.MjModel, g: int) -> tuple:
    return (int(model.geom_matid[g]), tuple(np.round(model.geom_rgba[g], 4)), int(model.geom_group[g]))


def merge_body_geoms(
    spec: mujoco.MjSpec,
    body_names: Iterable[str] | None = None,
    prefix: str = "merged",
    slices: int = 16,
    stacks: int = 8,
    min_group_size: int = 2,
) -> list[str]:
    """Per body, merge its visible primitive geoms into one visual mesh per (material, colour, group).

    Unlike `merge_static_geoms` the mesh is attached to the geoms' own body, in that body's frame, so it
    follows whatever moves the body later (per-episode prop poses written to ``model.body_pos``, mocap,
    joints): any body qualifies, and textured geoms are merged too (the mesh carries texture
    coordinates, see `primitive_mesh`; the mapping is close to, not exactly, MuJoCo's primitive one).
    body_names: the bodies to merge (``"world"`` for the world body); None: every body of ``spec``.
    Originals go to the hidden geom group 3: they keep colliding and blocking ``mj_ray``, nothing draws
    them. Returns the names of the added mesh geoms. Call it last in a scene's build, and only where no
    code changes a member geom's pose, size or colour after compiling.
    """
    model = spec.compile()
    spec_geoms = list(spec.geoms)
    if len(spec_geoms) != model.ngeom:
        raise RuntimeError(f"spec has {len(spec_geoms)} geoms but the compiled model {model.ngeom}")
    if body_names is None:
        bodies = list(range(model.nbody))
    else:
        bodies = []
        for name in body_names:
            bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            if bid < 0:
                names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(model.nbody)]
                raise ValueError(f"unknown body {name!r}; bodies: {names}")
            bodies.append(bid)
    wanted = set(bodies)
    groups: dict[tuple, list[int]] = defaultdict(list)
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        if b in wanted and _visible_primitive(model, g):
            groups[(b, *_group_key(model, g))].append(g)
    added = []
    for (b, matid, rgba, group), members in sorted(groups.items()):
        if len(members) < min_group_size:
            continue
        uniform = bool(matid >= 0 and model.mat_texuniform[matid])
        parts = []
        for g in members:
            part = primitive_mesh(int(model.geom_type[g]), model.geom_size[g], slices, stacks, uniform)
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, model.geom_quat[g])
            R = R.reshape(3, 3)
            parts.append(_Part(part.verts @ R.T + model.geom_pos[g], part.normals @ R.T, part.faces, part.uv))
        body_name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
        body = spec.worldbody if b == 0 else spec.body(body_name)
        if body is None:
            raise RuntimeError(f"body {b} has no name in the spec; name the bodies whose geoms are merged")
        name = f"{prefix}_{body_name if b else 'world'}_{len(added)}"
        _add_mesh_geom(spec, model, body, name, _fix_winding(_concat(parts)), matid, rgba, group)
        for g in members:
            spec_geoms[g].group = HIDDEN_GROUP
        added.append(name)
    return added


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
        groups[_group_key(model, g)].append(g)
    added = []
    for i, ((matid, rgba, group), members) in enumerate(sorted(groups.items())):
        if len(members) < min_group_size:
            continue
        parts = []
        for g in members:
            part = primitive_mesh(int(model.geom_type[g]), model.geom_size[g], slices, stacks)
            R = data.geom_xmat[g].reshape(3, 3)
            parts.append(_Part(part.verts @ R.T + data.geom_xpos[g], part.normals @ R.T, part.faces, part.uv))
        name = f"{prefix}_{i}"
        _add_mesh_geom(spec, model, spec.worldbody, name, _fix_winding(_concat(parts)), matid, rgba, group)
        for g in members:
            spec_geoms[g].group = HIDDEN_GROUP
        added.append(name)
    return added
