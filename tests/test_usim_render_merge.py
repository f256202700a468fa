"""merge_static_geoms: many static primitives -> a few visual meshes, same look, physics untouched."""

import mujoco
import numpy as np
import pytest

from usim.render import CameraRenderer
from usim.render.merge import HIDDEN_GROUP, merge_static_geoms, mergeable_geoms, primitive_mesh

G = mujoco.mjtGeom
TYPES = [G.mjGEOM_BOX, G.mjGEOM_SPHERE, G.mjGEOM_ELLIPSOID, G.mjGEOM_CYLINDER, G.mjGEOM_CAPSULE]


def _spec(n=30):
    rng = np.random.default_rng(0)
    spec = mujoco.MjSpec()
    spec.visual.map.znear = 0.001
    light = spec.worldbody.add_light()
    light.pos, light.dir = [0, 0, 3], [0, 0, -1]
    cam = spec.worldbody.add_camera()
    cam.name, cam.pos, cam.quat, cam.fovy = "c", [0, -3.2, 0.9], [0.78, 0.62, 0, 0], 60
    colours = [[0.8, 0.3, 0.2, 1], [0.2, 0.6, 0.8, 1]]
    holder = spec.worldbody.add_body(name="static_holder", pos=[0.3, 0.2, 0])  # welded: mergeable
    for i in range(n):
        parent = holder if i % 4 == 0 else spec.worldbody
        g = parent.add_geom(name=f"g{i}", type=TYPES[i % 5], rgba=colours[i % 2])
        g.size = [0.15 + 0.1 * rng.random(), 0.1 + 0.1 * rng.random(), 0.12 + 0.1 * rng.random()]
        g.pos = [rng.uniform(-1.5, 1.5), rng.uniform(-1, 1.5), rng.uniform(-0.3, 0.6)]
        q = rng.normal(size=4)
        g.quat = q / np.linalg.norm(q)
    moving = spec.worldbody.add_body(name="moving", pos=[0, 0, 1.2])
    moving.add_freejoint()
    moving.add_geom(name="free_box", type=G.mjGEOM_BOX, size=[0.1, 0.1, 0.1], rgba=colours[0])
    return spec


def _render(model):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with CameraRenderer(model, 96, 96) as r:
        rgb, depth = r.render_raw(data, "c")
        return rgb.astype(float), depth, r.scene.ngeom


def test_merged_world_looks_the_same_with_fewer_draws():
    spec = _spec()
    before, depth_before, n_before = _render(spec.compile())
    added = merge_static_geoms(spec)
    assert len(added) == 2  # one mesh per colour
    model = spec.compile()
    after, depth_after, n_after = _render(model)
    assert n_after == n_before - 30 + 2
    assert np.abs(after - before).mean() < 1.0  # tessellation differs a little at silhouettes
    near = depth_before < 20.0  # geometry (the far plane moves: the merged meshes change the extent)
    assert near.mean() > 0.1 and ((depth_after < 20.0) == near).mean() > 0.98
    assert (np.abs(depth_after - depth_before)[near] < 0.02).mean() > 0.97
    # the originals still collide and block rays, but are hidden from the cameras
    for i in range(30):
        gid = model.geom(f"g{i}").id
        assert model.geom_group[gid] == HIDDEN_GROUP and model.geom_contype[gid] == 1
    assert model.geom_group[model.geom("free_box").id] == 0  # on a free body: never merged
    for name in added:
        g = model.geom(name)
        assert g.contype[0] == 0 and g.conaffinity[0] == 0


def test_named_merge_and_bad_names():
    spec = _spec(10)
    assert merge_static_geoms(spec, ["g1", "g3"]) == ["merged_visual_0"]  # both the second colour
    with pytest.raises(ValueError, match="cannot be merged"):
        merge_static_geoms(_spec(10), ["free_box"])
    with pytest.raises(ValueError, match="unknown geom"):
        merge_static_geoms(_spec(10), ["nope"])


def test_mergeable_skips_moving_bodies():
    model = _spec(10).compile()
    ids = mergeable_geoms(model)
    assert model.geom("free_box").id not in ids and len(ids) == 10


@pytest.mark.parametrize("geom_type", TYPES)
def test_primitive_meshes_are_closed_and_outward(geom_type):
    size = [0.3, 0.2, 0.25]
    part = primitive_mesh(geom_type, size)
    v = part.verts[part.faces]
    cross = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    # signed volume (divergence theorem) is positive for outward faces and close to the analytic one
    volume = np.einsum("ij,ij->i", v[:, 0], cross).sum() / 6.0
    r, h = size[0], size[1]
    expected = {
        G.mjGEOM_BOX: 8 * 0.3 * 0.2 * 0.25,
        G.mjGEOM_SPHERE: 4 / 3 * np.pi * r**3,
        G.mjGEOM_ELLIPSOID: 4 / 3 * np.pi * 0.3 * 0.2 * 0.25,
        G.mjGEOM_CYLINDER: np.pi * r * r * 2 * h,
        G.mjGEOM_CAPSULE: np.pi * r * r * 2 * h + 4 / 3 * np.pi * r**3,
    }[geom_type]
    assert volume == pytest.approx(expected, rel=0.08)
    np.testing.assert_allclose(np.linalg.norm(part.normals, axis=1), 1.0, rtol=1e-6)
