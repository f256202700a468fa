"""Camera + underwater optics throughput: two cameras, scenes of ~20 and ~200 geoms, 128^2 and 224^2.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_render.py [--repeats 5] [--frames 20]
        [--tasks ScanShip-Ancient PickBlue-Factory] [--settings fast mujoco shadows]

Columns are env steps per second with TWO cameras (each rendered once per step, wall clock) and, in
brackets, CPU ms per step of this process (llvmpipe threads included), medians over repeats:
`raw` = updateScene + mjr_render + RGB readback; `+depth` = RGB and depth from the same render + depth
linearisation; `+optics` = `CameraRenderer.render` (depth + Beer-Lambert, lamps, snow, noise) as the env
uses it; `optics` = the numpy optics alone for two images.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from usim.render import CameraRenderer, WaterParams, apply_underwater_optics, pixel_rays  # noqa: E402


def scene_xml(n_geoms: int, seed: int = 0) -> str:
    """A floor, lights, two cameras on a 'vehicle', and n_geoms - 1 random primitives around them."""
    rng = np.random.default_rng(seed)
    kinds = ["box", "sphere", "cylinder", "capsule", "ellipsoid"]
    geoms = []
    for i in range(n_geoms - 1):
        x, y = rng.uniform(-6, 6, 2)
        z = rng.uniform(-9.5, -7)
        s = rng.uniform(0.1, 0.5, 3)
        r, g, b = rng.uniform(0.2, 1.0, 3)
        geoms.append(
            f'<geom name="g{i}" type="{kinds[i % 5]}" pos="{x:.2f} {y:.2f} {z:.2f}" '
            f'size="{s[0]:.2f} {s[1]:.2f} {s[2]:.2f}" rgba="{r:.2f} {g:.2f} {b:.2f} 1"/>'
        )
    return f"""
<mujoco>
  <visual><map znear="0.002" zfar="20"/><quality shadowsize="2048"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256"
             rgb1=".5 .45 .35" rgb2=".4 .35 .3"/>
    <material name="sand" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light pos="0 0 0" dir="0 0.3 -1" directional="true" castshadow="true"/>
    <light pos="2 2 -4" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="15 15 0.1" pos="0 0 -10" material="sand"/>
    <body name="rov" pos="0 -3 -7">
      <camera name="ego" pos="0.2 0 0" xyaxes="1 0 0 0 0.5 1" fovy="75"/>
      <camera name="wrist" pos="0.2 0 -0.2" xyaxes="1 0 0 0 1 0.3" fovy="75"/>
    </body>
    {"".join(geoms)}
  </worldbody>
</mujoco>"""


def _median_rates(fns: dict, frames: int, repeats: int) -> dict[str, tuple[float, float]]:
    """Per variant: (median steps/s by wall clock, median CPU ms per step of this process, rasteriser
    threads included). Variants are interleaved per repeat so load drift hits all alike; on a shared
    machine the CPU figure is the stable one (it is what parallel workers compete for)."""
    for fn in fns.values():
        fn()  # warm-up (shader compile, texture upload)
    rates: dict[str, list[float]] = {k: [] for k in fns}
    cpu: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0, c0 = time.perf_counter(), time.process_time()
            for _ in range(frames):
                fn()
            rates[name].append(frames / (time.perf_counter() - t0))
            cpu[name].append(1e3 * (time.process_time() - c0) / frames)
    return {k: (statistics.median(rates[k]), statistics.median(cpu[k])) for k in fns}


def synthetic_world(n_geoms: int):
    model = mujoco.MjModel.from_xml_string(scene_xml(n_geoms))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data, ["ego", "wrist"], None


def task_world(task_id: str):
    """The real world of a usim task after reset(seed=0): its robot cameras and its drawn water."""
    import usim

    env = usim.make(task_id)
    env.reset(seed=0)
    sim = env.unwrapped.sim
    return sim.model, sim.data, list(sim.cameras), env


def _cylinder_mesh(centre, radius: float = 0.1, half_height: float = 0.3, n: int = 16):
    """Vertices and faces of a closed n-sided cylinder (for the merged-mesh comparison)."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.c_[radius * np.cos(a), radius * np.sin(a)] + centre[:2]
    verts = np.r_[
        np.c_[ring, np.full(n, centre[2] - half_height)], np.c_[ring, np.full(n, centre[2] + half_height)]
    ]
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [[i, j, n + j], [i, n + j, n + i]]
    for i in range(1, n - 1):
        faces += [[0, i + 1, i], [n, n + i, n + i + 1]]
    return verts, np.array(faces)


def merge_world(n: int, merged: bool):
    """n static cylinders in view, as n geoms or as ONE visual mesh (same triangles, one draw call)."""
    rng = np.random.default_rng(0)
    centres = np.c_[rng.uniform(-3, 3, (n, 2)), rng.uniform(-6, -4, n)]
    spec = mujoco.MjSpec()
    spec.visual.map.znear = 0.001
    light = spec.worldbody.add_light()
    light.pos, light.dir = [0, 0, 2], [0, 0, -1]
    for name in ("ego", "wrist"):
        cam = spec.worldbody.add_camera()
        cam.name, cam.pos, cam.quat, cam.fovy = name, [0, -6, -3], [0.92, 0.38, 0, 0], 75
    if merged:
        verts, faces, offset = [], [], 0
        for c in centres:
            v, f = _cylinder_mesh(c)
            verts.append(v)
            faces.append(f + offset)
            offset += len(v)
        mesh = spec.add_mesh()
        mesh.name = "merged"
        mesh.uservert = np.concatenate(verts).ravel().tolist()
        mesh.userface = np.concatenate(faces).ravel().tolist()
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        g = spec.worldbody.add_geom()
        g.type, g.meshname, g.contype, g.conaffinity = mujoco.mjtGeom.mjGEOM_MESH, "merged", 0, 0
        g.rgba = [0.8, 0.5, 0.3, 1]
    else:
        for c in centres:
            g = spec.worldbody.add_geom()
            g.type, g.size, g.pos, g.rgba = (
                mujoco.mjtGeom.mjGEOM_CYLINDER,
                [0.1, 0.3, 0],
                c,
                [0.8, 0.5, 0.3, 1],
            )
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data, ["ego", "wrist"], None


SETTINGS = {  # CameraRenderer options per row label
    "fast": dict(),  # the defaults: no shadows/reflections/skybox/MSAA, <= 16 facets
    "mujoco": dict(multisample=None, max_geom_slices=None),  # the model's own MSAA and facets
    "shadows": dict(shadows=True, reflections=True, multisample=None, max_geom_slices=None),
}


def bench(
    world, size: int, frames: int, repeats: int, setting: str = "fast"
) -> dict[str, tuple[float, float]]:
    model, data, cams, owner = world
    water = WaterParams.jerlov("coastal", light_on=True, marine_snow=1.0, noise_std=0.01)
    rng = np.random.default_rng(0)
    with CameraRenderer(model, size, size, **SETTINGS[setting]) as r:

        def raw():
            for cam in cams:
                r.render_raw(data, cam, depth=False)

        def with_depth():
            for cam in cams:
                r.render_raw(data, cam)

        def with_optics():
            r.render(data, cams, water, rng)

        rgb, depth = r.render_raw(data, cams[0])
        ray, cos_axis = pixel_rays(size, size, float(model.camera(cams[0]).fovy[0]))
        geometry = dict(ray_factor=ray, cos_off_axis=cos_axis, sky_mask=depth >= 0.999 * r.clip_planes()[1])

        def optics_only():
            for _ in cams:
                apply_underwater_optics(rgb, depth, water, 7.0, rng, **geometry)

        fns = {"raw": raw, "+depth": with_depth, "+optics": with_optics, "optics": optics_only}
        return _median_rates(fns, frames, repeats)


def merge_gain(task_id: str, frames: int, repeats: int) -> str:
    """CPU ms per step (two 128^2 cameras, RGB + depth) of a task world before / after merging every
    mergeable static geom (an upper bound: a scene should merge only geoms it never moves)."""
    from usim.render import merge_static_geoms

    model, data, cams, env = task_world(task_id)
    sim = env.unwrapped.sim
    added = merge_static_geoms(sim.spec)
    merged = sim.spec.compile()
    merged_data = mujoco.MjData(merged)
    merged_data.qpos[:] = data.qpos
    mujoco.mj_forward(merged, merged_data)
    out = []
    for m, d in ((model, data), (merged, merged_data)):
        with CameraRenderer(m, 128, 128) as r:
            res = _median_rates({"x": lambda r=r, d=d: [r.render_raw(d, c) for c in cams]}, frames, repeats)
            out.append((res["x"][1], r.scene.ngeom))
    env.close()
    return f"| {task_id} | {out[0][1]} -> {out[1][1]} | {len(added)} | {out[0][0]:.2f} -> {out[1][0]:.2f} |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--geoms", type=int, nargs="*", default=[20, 200])
    ap.add_argument("--tasks", nargs="*", default=[], help="also measure these usim task worlds")
    ap.add_argument("--sizes", type=int, nargs="+", default=[128, 224])
    ap.add_argument("--settings", nargs="+", default=["fast"], choices=list(SETTINGS))
    ap.add_argument("--merge-tasks", nargs="*", default=[], help="CPU before/after merge_static_geoms")
    ap.add_argument(
        "--merge", type=int, default=0, help="also compare N static cylinders as N geoms vs one merged mesh"
    )
    args = ap.parse_args()
    print(
        f"mujoco {mujoco.__version__}, MUJOCO_GL={os.environ.get('MUJOCO_GL')}, two cameras per step, "
        f"{os.cpu_count()} CPUs, load average at start {os.getloadavg()[0]:.2f}"
    )
    print(f"median of {args.repeats} repeats x {args.frames} steps; wall steps/s (CPU ms per step)")
    cols = ["raw", "+depth", "+optics", "optics"]
    head = f"| {'world':>18} | {'geoms':>5} | {'size':>4} | {'setting':>7} | "
    print(head + " | ".join(f"{c:>15}" for c in cols) + " |")
    print("|" + "---|" * (4 + len(cols)))
    worlds = [(f"synthetic-{n}", lambda n=n: synthetic_world(n)) for n in args.geoms]
    worlds += [(t, lambda t=t: task_world(t)) for t in args.tasks]
    if args.merge:
        worlds += [(f"{args.merge}-cyl-geoms", lambda: merge_world(args.merge, False))]
        worlds += [(f"{args.merge}-cyl-1-mesh", lambda: merge_world(args.merge, True))]
    for label, make_world in worlds:
        world = make_world()
        for setting in args.settings:
            for size in args.sizes:
                res = bench(world, size, args.frames, args.repeats, setting)
                cells = " | ".join(f"{res[c][0]:7.1f} ({res[c][1]:5.2f})" for c in cols)
                print(
                    f"| {label:>18} | {world[0].ngeom:>5} | {size:>4} | {setting:>7} | {cells} |", flush=True
                )
        if world[3] is not None:
            world[3].close()
    if args.merge_tasks:
        print("\n| task | drawn geoms | meshes added | CPU ms per step (2 x 128^2, RGB+depth) |")
        print("|---|---|---|---|")
        for task_id in args.merge_tasks:
            print(merge_gain(task_id, args.frames, args.repeats), flush=True)
    print(f"load average at end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
