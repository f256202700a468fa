"""Simulator throughput, one process: physics steps/s (real-time factor) and env steps/s with two cameras.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_sim.py [--task GotoPoint-TestBasin] [--repeats 5]

Rows: raw ``mj_step`` (no hydrodynamics, the floor), ``Simulator.step`` with the Fossen wrench every physics
step (default) and every 2nd/4th step, then ``UsimEnv.step`` without cameras, with two 128² cameras raw,
and with two 128² cameras + underwater optics (the collection setting). Each figure is the median of
``--repeats`` runs; the machine's load matters, so compare rows of one run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import usim  # noqa: E402
from usim.sim import SimConfig, Simulator  # noqa: E402


def _median_rate(fn, n: int, repeats: int) -> float:
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn(n)
        rates.append(n / (time.perf_counter() - t))
    return statistics.median(rates)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="GotoPoint-TestBasin")
    ap.add_argument("--robot", default="arm", choices=["arm", "stereo"])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--control-steps", type=int, default=50)
    ap.add_argument("--image-size", type=int, default=128)
    args = ap.parse_args()
    task_cls = usim.get_task(args.task)
    rows: list[tuple[str, float, float]] = []  # (name, steps/s, real-time factor)
    rng = np.random.default_rng(0)
    actions = np.clip(rng.normal(0, 0.4, size=(args.control_steps, 13)), -1, 1)

    sim = Simulator(task_cls.scene, robot=args.robot)
    m, d = sim.model, sim.data
    dt = m.opt.timestep
    n_phys = args.control_steps * sim.n_substeps

    def raw(n):
        for _ in range(n):
            mujoco.mj_step(m, d)

    r = _median_rate(raw, n_phys, args.repeats)
    rows.append(("mj_step only (no hydrodynamics)", r, r * dt))
    for every in (1, 2, 4):
        s = Simulator(task_cls.scene, robot=args.robot, config=SimConfig(hydro_every=every))

        def run(n, s=s):
            s.reset(0)
            for k in range(n):
                s.step(actions[k % len(actions)])

        r = _median_rate(run, args.control_steps, args.repeats) * s.n_substeps
        rows.append((f"Simulator.step, Fossen every {every} physics step(s)", r, r * dt))
        s.close()

    for label, kw in [
        ("UsimEnv.step, no cameras", dict(cameras=False)),
        (f"UsimEnv.step, 2 cameras {args.image_size}² raw", dict(underwater_optics=False)),
        (f"UsimEnv.step, 2 cameras {args.image_size}² + water optics", dict()),
    ]:
        env = usim.make(args.task, image_size=args.image_size, **kw)
        env.reset(seed=0)

        def run_env(n, env=env):
            for k in range(n):
                _, _, term, trunc, _ = env.step(actions[k % len(actions)].astype(np.float32))
                if term or trunc:
                    env.reset(seed=k)

        env.step(actions[0].astype(np.float32))  # warm the GL context
        r = _median_rate(run_env, args.control_steps, args.repeats)
        rows.append((label, r, r * env.control_dt))
        env.close()

    print(
        f"task {args.task} (scene {task_cls.scene}), robot {args.robot} for the physics rows; "
        f"physics {1 / dt:.0f} Hz, control {1 / sim.control_dt:.0f} Hz; median of {args.repeats}"
    )
    print(f"{'what':58s} {'steps/s':>10s} {'x real time':>12s}")
    for name, rate, rtf in rows:
        unit = "phys" if not name.startswith("UsimEnv") else "env"
        print(f"{name:58s} {rate:10.0f} {rtf:12.1f}   ({unit} steps)")


if __name__ == "__main__":
    main()
