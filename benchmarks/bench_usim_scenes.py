"""Per-scene cost of the USIM worlds: build, reset, one control step (+ task evaluate), one render of the two
robot cameras. Prints medians over repeats; run ``python benchmarks/bench_usim_scenes.py [--size 128]``."""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from usim.sim import SimConfig, Simulator  # noqa: E402
from usim.tasks import get_task  # noqa: E402

ONE_TASK_PER_SCENE = (
    "PickBlue-Shallow",
    "InspectPipe-Sea",
    "InspectPipe-Pool",
    "GotoChargeStation",
    "GotoWaterTower",
    "FollowBoat",
    "PickBlue-Factory",
    "ScanShip-Modern",
    "ScanShip-Ancient",
)


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", type=int, default=128, help="camera image side (px)")
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    print(
        f"{'scene':18s} {'task':20s} {'geoms':>5s} {'build ms':>9s} {'reset ms':>9s} {'step ms':>8s} "
        f"{'render ms':>10s}"
    )
    for task_id in ONE_TASK_PER_SCENE:
        row = _bench_one(task_id, args.size, args.repeats)
        print(
            f"{row['scene']:18s} {task_id:20s} {row['geoms']:5d} {row['build']:9.1f} {row['reset']:9.1f} "
            f"{row['step']:8.2f} {row['render']:10.1f}"
        )


def _bench_one(task_id: str, size: int, repeats: int) -> dict:
    task = get_task(task_id)()
    t = time.perf_counter()
    sim = Simulator(task.scene, task, config=SimConfig(image_size=(size, size)))
    build = 1e3 * (time.perf_counter() - t)
    seeds = iter(range(10_000))
    reset = _median_ms(lambda: sim.reset(next(seeds)), max(3, repeats // 4))
    sim.render_cameras()  # GL context and texture upload outside the timing

    def step():
        sim.step(np.zeros(13))
        task.evaluate(sim)

    row = {
        "scene": task.scene,
        "geoms": sim.model.ngeom,
        "build": build,
        "reset": reset,
        "step": _median_ms(step, repeats),
        "render": _median_ms(sim.render_cameras, repeats),
    }
    sim.close()
    return row


if __name__ == "__main__":
    main()
