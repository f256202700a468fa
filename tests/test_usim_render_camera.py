"""EGL camera rendering: depth linearisation, one render per camera, determinism, in_view (headless)."""

import mujoco
import numpy as np
import pytest

from usim.render import (
    CameraRenderer,
    WaterParams,
    in_view,
    pixel_directions,
    project_point,
    view_up_component,
)

_XML = """
<mujoco>
  <visual><map znear="0.005" zfar="40"/></visual>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <camera name="down" pos="0 0 -2" fovy="60"/>
    <camera name="wide" pos="0 0 -2" fovy="90"/>
    <geom name="floor" type="box" size="6 6 0.05" pos="0 0 -5.05" rgba="0.8 0.7 0.5 1"/>
    <body name="marker" pos="0.9 0.5 -4.0">
      <geom type="sphere" size="0.12" rgba="1 0 0 1"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def world():
    model = mujoco.MjModel.from_xml_string(_XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


@pytest.fixture(scope="module")
def renderer(world):
    r = CameraRenderer(world[0], width=96, height=64)
    yield r
    r.close()


def test_depth_linearised_against_known_plane(world, renderer):
    model, data = world
    rgb, depth = renderer.render_raw(data, "down")
    assert rgb.shape == (64, 96, 3) and depth.shape == (64, 96)
    # the floor's top face is 3 m below the camera; depth is along the optical axis, so the
    # perpendicular plane reads 3 m in every pixel that sees it (corners included)
    assert depth[32, 10] == pytest.approx(3.0, rel=0.02)
    assert depth[0, 0] == pytest.approx(3.0, rel=0.02)
    # the marker sphere is nearer than the floor where it appears
    u, v, forward, _ = project_point(model, data, "down", model.body("marker").pos, 96, 64)
    assert depth[round(v), round(u)] < 2.1


def test_rgb_and_depth_from_one_render_per_camera(world, renderer, monkeypatch):
    calls = []
    real = mujoco.mjr_render

    def counting(*args):
        calls.append(1)
        return real(*args)

    monkeypatch.setattr(mujoco, "mjr_render", counting)
    images = renderer.render(world[1], ["down", "wide"], WaterParams.jerlov("coastal"), None)
    assert len(calls) == 2
    assert set(images) == {"down", "wide"}
    for im in images.values():
        assert im.dtype == np.uint8 and im.shape == (64, 96, 3) and im.std() > 1


def test_marker_rendered_where_projected(world, renderer):
    model, data = world
    rgb, _ = renderer.render_raw(data, "down")
    red = (rgb[..., 0] > 150) & (rgb[..., 1] < 80) & (rgb[..., 2] < 80)
    assert red.sum() > 5
    rows, cols = np.nonzero(red)
    u, v, _, _ = project_point(model, data, "down", model.body("marker").pos, 96, 64)
    assert abs(cols.mean() + 0.5 - u) < 1.5 and abs(rows.mean() + 0.5 - v) < 1.5


def test_sensorsize_camera_projection_matches_render():
    xml = """<mujoco><visual><map znear="0.002" zfar="40"/></visual><worldbody><light pos="0 0 3"/>
      <camera name="s" pos="0 0 0" sensorsize="0.006 0.004" focal="0.004 0.004" resolution="96 64"
              principal="0.0005 0.0003"/>
      <geom type="box" size="10 10 0.01" pos="0 0 -5" rgba=".5 .5 .5 1"/>
      <geom type="sphere" size="0.1" pos="0.9 0.5 -4" rgba="1 0 0 1"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with CameraRenderer(model, 96, 64) as r:
        rgb, depth = r.render_raw(data, "s")
    rows, cols = np.nonzero((rgb[..., 0] > 150) & (rgb[..., 1] < 80))
    u, v, _, _ = project_point(model, data, "s", (0.9, 0.5, -4), 96, 64)
    assert abs(cols.mean() + 0.5 - u) < 1.0 and abs(rows.mean() + 0.5 - v) < 1.0
    assert depth[5, 5] == pytest.approx(4.99, rel=0.02)


def test_render_deterministic_for_fixed_rng(world, renderer):
    water = WaterParams.jerlov("turbid", marine_snow=3.0, noise_std=0.01, light_on=True)
    a = renderer.render(world[1], ["down"], water, np.random.default_rng(11))["down"]
    b = renderer.render(world[1], ["down"], water, np.random.default_rng(11))["down"]
    c = renderer.render(world[1], ["down"], water, np.random.default_rng(12))["down"]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_water_changes_the_image_as_expected(world, renderer):
    data = world[1]
    raw = renderer.render(data, "down", None, None)["down"].astype(float)
    clear = renderer.render(data, "down", WaterParams.jerlov("I"), None, camera_depth_m=2.0)["down"]
    murky_water = WaterParams.jerlov("very_turbid", light_on=False, auto_exposure=0.0)
    murky = renderer.render(data, "down", murky_water, None, 2.0)["down"]
    # in clear water the floor loses red relative to blue; in very turbid water 3 m away it is gone
    assert clear[..., 0].mean() / clear[..., 2].mean() < raw[..., 0].mean() / raw[..., 2].mean()
    # 3 m of very turbid water leave only the veiling light, darker looking down (up component < 0)
    up = view_up_component(pixel_directions(96, 64, 60.0), data.cam_xmat[0])[32, 10]
    assert up < -0.8  # 34 deg off the downward axis
    bs = np.array(murky_water.backscatter) * murky_water.sunlight(2.0) * (1 + 0.5 * up)
    np.testing.assert_allclose(murky[32, 10] / 255.0, bs, atol=0.004)


def test_water_is_lighter_looking_up_than_down():
    xml = """<mujoco><visual><map znear="0.005" zfar="40"/></visual><worldbody>
      <camera name="up" pos="0 0 -5" xyaxes="1 0 0 0 -1 0"/>
      <camera name="down" pos="0 0 -5" xyaxes="1 0 0 0 1 0"/>
      <geom type="sphere" size="0.1" pos="0 0 -50" contype="0" conaffinity="0"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    water = WaterParams.jerlov("coastal", auto_exposure=0.0)
    with CameraRenderer(model, 32, 32) as r:
        images = r.render(data, ["up", "down"], water, None)
    assert images["up"].mean() > 2 * images["down"].mean()


def test_two_renderers_in_one_process_alternate(world, renderer):
    model, data = world
    first = renderer.render(data, ["down"], None, None)["down"]
    with CameraRenderer(model, width=96, height=64) as other:
        second = other.render(data, ["down"], None, None)["down"]
        again = renderer.render(data, ["down"], None, None)["down"]
    np.testing.assert_array_equal(first, second)
    np.testing.assert_array_equal(first, again)


def test_orthographic_camera_rejected():
    xml = '<mujoco><worldbody><camera name="o" projection="orthographic" fovy="2"/></worldbody></mujoco>'
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with pytest.raises(ValueError, match="orthographic"):
        in_view(model, data, "o", (0, 0, -1), 32, 32)
    with CameraRenderer(model, 32, 32) as r, pytest.raises(ValueError, match="orthographic"):
        r.render_raw(data, "o")


def test_unknown_camera_lists_cameras(world, renderer):
    with pytest.raises(ValueError, match="down.*wide"):
        renderer.render(world[1], ["nope"], None, None)


def test_close_and_context_manager(world):
    q = world[0].vis.quality
    before = (q.offsamples, q.numslices, q.numstacks)
    with CameraRenderer(world[0], width=32, height=32, multisample=0, max_geom_slices=8) as r:
        assert (q.offsamples, q.numslices, q.numstacks) == before  # the model's settings are left alone
        assert r.render(world[1], ["down"], None, None)["down"].shape == (32, 32, 3)
    assert r.closed
    with pytest.raises(RuntimeError, match="closed"):
        r.render_raw(world[1], "down")
    r.close()  # idempotent


def test_in_view_cases(world):
    model, data = world
    assert in_view(model, data, "down", (0, 0, -5), 128, 128)
    assert not in_view(model, data, "down", (0, 0, 1), 128, 128)  # behind the camera
    assert in_view(model, data, "down", (0, 2.5, -7), 128, 128)  # half-height at 5 m: 2.89 m
    assert not in_view(model, data, "down", (0, 3.2, -7), 128, 128)
    assert not in_view(model, data, "down", (5, 0, -7), 128, 128)  # square image: half-width 2.89 m
    assert in_view(model, data, "down", (5, 0, -7), 256, 128)  # wide image: half-width 5.77 m
    assert not in_view(model, data, "down", (0, 0, -7), 128, 128, max_range=3.0)
    assert in_view(model, data, "down", (0, 0, -4), 128, 128, max_range=3.0)
    with pytest.raises(ValueError, match="cameras in this model"):
        in_view(model, data, "nope", (0, 0, -5), 128, 128)
