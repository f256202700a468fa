"""The nine USIM scenes and the six graspable objects: compile, geom budget, randomisation, landmarks."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from usim.objects import OBJECTS, WATER_DENSITY, add_object, object_def
from usim.scenes import get_scene, list_scenes
from usim.scenes.base import FAR_CLIP_M, NEAR_CLIP_M, clip_planes, configure_visual, set_clip_planes

SCENES = (
    "seabed",
    "pipeline",
    "pool",
    "charging_station",
    "lake",
    "open_sea",
    "factory",
    "modern_wreck",
    "ancient_wreck",
)
GEOM_BUDGET = 300


class _Sim:
    """The slice of the Simulator a scene's ``randomize`` touches (model + data)."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.data = mujoco.MjData(model)


@pytest.fixture(scope="module")
def worlds():
    out = {}
    for name in SCENES:
        scene = get_scene(name)()
        spec = mujoco.MjSpec()
        scene.build(spec, np.random.default_rng(0))
        out[name] = (scene, _Sim(spec.compile()))
    return out


def test_all_nine_scenes_registered():
    assert set(SCENES) <= set(list_scenes())


def test_unknown_scene_lists_valid_names():
    with pytest.raises(KeyError, match="seabed"):
        get_scene("atlantis")


@pytest.mark.parametrize("name", SCENES)
def test_scene_compiles_under_geom_budget(worlds, name):
    scene, sim = worlds[name]
    print(f"{name}: {sim.model.ngeom} geoms, {sim.model.ntex} textures, {sim.model.nbody} bodies")
    assert 0 < scene.geom_count == sim.model.ngeom <= GEOM_BUDGET
    assert sim.model.ntex >= 2, "each scene carries its own procedural textures"


def _static_state(sim: _Sim) -> np.ndarray:
    m = sim.model
    return np.concatenate(
        [m.body_pos.ravel(), m.body_quat.ravel(), m.light_dir.ravel(), m.light_diffuse.ravel()]
    )


@pytest.mark.parametrize("name", SCENES)
def test_randomize_is_deterministic_and_varies(worlds, name):
    scene, sim = worlds[name]
    a = scene.randomize(sim, np.random.default_rng(5))
    state_a = _static_state(sim)
    scene.randomize(sim, np.random.default_rng(9))
    state_b = _static_state(sim)
    b = scene.randomize(sim, np.random.default_rng(5))
    assert np.array_equal(state_a, _static_state(sim)), "same seed must give the same world"
    assert not np.array_equal(state_a, state_b), "different seeds must move something"
    assert a.water == b.water and np.array_equal(a.current, b.current)
    assert np.linalg.norm(a.current) <= scene.current_speed + 1e-9


@pytest.mark.parametrize("name", [n for n in SCENES if n not in ("factory", "pool")])
def test_floor_height_matches_the_heightfield(worlds, name):
    scene, sim = worlds[name]
    mujoco.mj_forward(sim.model, sim.data)
    terrain = scene.terrain
    floor_geom = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_GEOM, terrain_name(sim.model))
    rng = np.random.default_rng(0)
    gid = np.zeros(1, np.int32)
    for _ in range(20):
        x, y = rng.uniform(-0.9, 0.9, size=2) * np.array([terrain.half_x, terrain.half_y])
        geomgroup = None
        dist = mujoco.mj_ray(
            sim.model, sim.data, np.array([x, y, 50.0]), np.array([0, 0, -1.0]), geomgroup, 1, -1, gid
        )
        if gid[0] != floor_geom:
            continue  # a prop is in the way
        assert abs((50.0 - dist) - scene.floor_height(x, y)) < 0.03


def terrain_name(model: mujoco.MjModel) -> str:
    for i in range(model.ngeom):
        if model.geom_type[i] == mujoco.mjtGeom.mjGEOM_HFIELD:
            return model.geom(i).name
    raise AssertionError("no heightfield")


def test_landmarks_follow_the_randomised_bodies(worlds):
    for name, attr in (("pipeline", "pipe_route"), ("pool", "pipe_route")):
        scene, sim = worlds[name]
        routes = []
        for seed in (1, 2):
            scene.randomize(sim, np.random.default_rng(seed))
            mujoco.mj_forward(sim.model, sim.data)
            routes.append(getattr(scene, attr)(sim.model, sim.data))
        assert routes[0].shape[1] == 3 and not np.allclose(routes[0], routes[1])
        (x0, x1), (y0, y1) = scene.bounds
        assert np.all(routes[0][:, 0] > x0 - 3) and np.all(routes[0][:, 0] < x1 + 3)
    for name in ("modern_wreck", "ancient_wreck"):
        scene, sim = worlds[name]
        scene.randomize(sim, np.random.default_rng(3))
        mujoco.mj_forward(sim.model, sim.data)
        hull = scene.hull_frame(sim.model, sim.data)
        assert hull.half_length > hull.half_beam > 0 and hull.height > 0
        assert abs(hull.center[2] - scene.floor_z) < 0.2
    scene, sim = worlds["charging_station"]
    scene.randomize(sim, np.random.default_rng(3))
    mujoco.mj_forward(sim.model, sim.data)
    dock = scene.dock_point(sim.model, sim.data)
    assert scene.floor_z < dock[2] < scene.floor_z + 3.0
    scene, sim = worlds["lake"]
    axis = scene.tower_axis(sim.model, sim.data)
    assert abs(axis[2] - scene.floor_z) < 1e-6


def test_factory_tables_are_surfaces(worlds):
    scene, sim = worlds["factory"]
    scene.randomize(sim, np.random.default_rng(0))
    mujoco.mj_forward(sim.model, sim.data)
    assert len(scene.surfaces) == 3
    rng = np.random.default_rng(1)
    for surface in scene.surfaces:
        center, _ = scene.surface_frame(sim.model, sim.data, surface)
        p = scene.sample_on_surface(sim.model, sim.data, rng, surface, margin=0.1)
        assert abs(p[2] - center[2]) < 1e-9 and np.hypot(*(p - center)[:2]) < 0.7


def test_open_sea_boat_is_mocap(worlds):
    scene, sim = worlds["open_sea"]
    scene.set_boat(sim.model, sim.data, (3.0, -2.0), 0.5)
    mujoco.mj_forward(sim.model, sim.data)
    bid = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, scene.boat_body)
    assert np.allclose(sim.data.xpos[bid], [3.0, -2.0, 0.0])


def test_scenes_look_different(worlds):
    """A fixed camera over each scene's floor sees a different mean colour (raw render, no water)."""
    try:
        means = {}
        for name, (scene, sim) in worlds.items():
            mujoco.mj_forward(sim.model, sim.data)
            with mujoco.Renderer(sim.model, 32, 32) as r:
                cam = mujoco.MjvCamera()
                cam.lookat[:] = [2.0, 1.0, scene.floor_z + 0.5]
                cam.distance, cam.azimuth, cam.elevation = 8.0, 30.0, -35.0
                r.update_scene(sim.data, cam)
                means[name] = r.render().reshape(-1, 3).mean(0)
    except Exception as e:  # no GL on this machine
        pytest.skip(f"rendering unavailable: {e}")
    names = list(means)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert np.abs(means[a] - means[b]).max() > 3.0, (
                f"{a} and {b} look alike: {means[a]} vs {means[b]}"
            )


# ------------------------------------------------------------------------------------------------ clip planes
def _camera_world(far_body_m: float | None) -> mujoco.MjModel:
    """A camera looking down at a plate 2.5 cm away (an object between the jaws) over a floor 2.95 m down;
    optionally a body ``far_body_m`` away, which only grows the model's extent."""
    spec = mujoco.MjSpec()
    configure_visual(spec)
    wb = spec.worldbody
    wb.add_light(pos=[0.0, 0.0, 2.0], dir=[0.0, 0.0, -1.0])
    wb.add_camera(name="cam", pos=[0.0, 0.0, 0.0], fovy=60.0)  # looks along -z
    box = mujoco.mjtGeom.mjGEOM_BOX
    wb.add_geom(type=box, size=[0.004, 0.004, 0.002], pos=[0.0, 0.0, -0.027], rgba=[1, 0, 0, 1])
    wb.add_geom(type=box, size=[2.0, 2.0, 0.05], pos=[0.0, 0.0, -3.0], rgba=[0.8, 0.7, 0.5, 1])
    if far_body_m is not None:
        far = wb.add_body(pos=[0.0, far_body_m, -3.0])
        far.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[1.0])
    return spec.compile()


def test_clip_planes_are_metres_whatever_the_world_contains():
    """Two worlds whose extents differ ~26x clip at the same distances once ``set_clip_planes`` ran, and the
    plate 2.5 cm from the camera renders at its true depth in both (MuJoCo's relative znear alone put the
    near plane beyond it in the larger world)."""
    from usim.render import CameraRenderer

    small, large = _camera_world(None), _camera_world(150.0)
    assert large.stat.extent > 20 * small.stat.extent, (large.stat.extent, small.stat.extent)
    assert clip_planes(large)[0] > 0.025, "premise: the relative near clip cuts the plate in the big world"
    for model in (small, large):
        near, far = set_clip_planes(model)
        assert near == pytest.approx(NEAR_CLIP_M, rel=1e-6) and far == pytest.approx(FAR_CLIP_M, rel=1e-6)
    assert clip_planes(small) == pytest.approx(clip_planes(large), rel=1e-6)
    for model in (small, large):
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        try:
            r = CameraRenderer(model, width=64, height=64)
        except Exception as e:  # no GL on this machine
            pytest.skip(f"rendering unavailable: {e}")
        try:
            assert r.clip_planes() == pytest.approx((NEAR_CLIP_M, FAR_CLIP_M), rel=1e-6)
            rgb, depth = r.render_raw(data, "cam")
        finally:
            r.close()
        assert depth[32, 32] == pytest.approx(0.025, abs=2e-4), "the plate near the camera"
        assert rgb[32, 32, 0] > 150 and rgb[32, 32, 1] < 80
        assert depth[2, 2] == pytest.approx(2.95, rel=1e-3), "the floor, read in metres"


def test_set_clip_planes_rejects_bad_distances_and_updates_the_spec():
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[1.0], pos=[0.0, 0.0, -2.0])
    model = spec.compile()
    for near, far in ((0.0, 10.0), (0.5, 0.1), (0.01, float("inf"))):
        with pytest.raises(ValueError, match="near"):
            set_clip_planes(model, near, far)
    set_clip_planes(model, 0.02, 50.0, spec=spec)
    assert clip_planes(spec.compile()) == pytest.approx((0.02, 50.0), rel=1e-6)  # same spec, same planes


# ------------------------------------------------------------------------------------------------ objects
def test_six_objects_fit_the_jaws_and_sink():
    assert sorted(OBJECTS) == sorted(["blue", "blueX", "pipe0", "pipe1", "red", "redX"])
    for obj in OBJECTS.values():
        assert 0.02 <= obj.grasp_width <= 0.03, obj.name  # jaws open 0-15 mm per side
        buoyancy = WATER_DENSITY * obj.volume
        assert 0.6 * obj.mass < buoyancy < obj.mass, f"{obj.name} must be slightly negatively buoyant"


def test_unknown_object_lists_valid_names():
    with pytest.raises(KeyError, match="pipe0"):
        object_def("sponge")


def test_objects_settle_on_a_table_and_stay():
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.005
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[1, 1, 0.05], pos=[0, 0, -0.05])
    for k, name in enumerate(OBJECTS):
        obj = object_def(name)
        add_object(spec, name, pos=(-0.75 + 0.3 * k, 0.0, obj.half_height + 0.003))
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    start = {n: data.xpos[model.body(object_def(n).body_name).id].copy() for n in OBJECTS}
    for _ in range(400):  # 2 s
        mujoco.mj_step(model, data)
    for n in OBJECTS:
        p = data.xpos[model.body(object_def(n).body_name).id]
        assert np.linalg.norm(p - start[n]) < 0.01, f"{n} moved {p - start[n]}"


def test_object_buoyancy_leaves_a_small_net_weight():
    """gravcomp = rho V / m: a free object accelerates down at g (1 - rho_water / rho_object) ~ 2.3 m/s^2."""
    spec = mujoco.MjSpec()
    add_object(spec, "pipe1", pos=(0.0, 0.0, 0.0))
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    expected = -9.81 * (1.0 - WATER_DENSITY / 1300.0)
    assert abs(data.qacc[2] - expected) < 0.05
