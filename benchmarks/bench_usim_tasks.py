"""Task feasibility: the ground-truth experts run each task to termination; prints success, duration, path
and ℓ per task. ``python benchmarks/bench_usim_tasks.py [--seeds 11,12,13] [--no-noise] [--tasks ...]``
(cameras off: the experts steer by ground truth, so this measures the tasks, not the renderer)."""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

import usim.env  # noqa: E402
from usim.experts.registry import make_expert  # noqa: E402
from usim.tasks import get_task, list_tasks  # noqa: E402

PAPER_ORDER = [
    *(
        f"Pick{o}-{s}"
        for s in ("Factory", "Shallow")
        for o in ("Blue", "BlueX", "Pipe0", "Pipe1", "Red", "RedX")
    ),
    "GotoChargeStation",
    "GotoWaterTower",
    "InspectPipe-Pool",
    "InspectPipe-Sea",
    "ScanShip-Ancient",
    "ScanShip-Modern",
    "TransferRed-Shallow",
    "FollowBoat",
]


def run_episode(env, seed: int, noise: bool) -> dict:
    obs, info = env.reset(seed=seed)
    expert = make_expert(env, noise=noise, seed=seed)
    expert.reset(obs, info)
    while True:
        _, executed = expert.act(obs, info)
        obs, _, terminated, truncated, info = env.step(executed)
        if terminated or truncated:
            break
    return info


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", default="11,12,13")
    ap.add_argument("--no-noise", action="store_true")
    ap.add_argument("--tasks", nargs="*", default=None, help="task ids (default: the paper's twenty)")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    tasks = args.tasks or [t for t in PAPER_ORDER if t in list_tasks()]
    print(f"{'task':22s} {'success':>8s} {'median s':>9s} {'path m':>7s} {'ℓ m':>6s} {'wall s':>7s}")
    total = wins = 0
    for task_id in tasks:
        get_task(task_id)  # a clear KeyError for unknown ids
        env = usim.env.make(task_id, cameras=False)
        t0 = time.perf_counter()
        infos = [run_episode(env, s, noise=not args.no_noise) for s in seeds]
        env.close()
        ok = sum(bool(i["success"]) for i in infos)
        total, wins = total + len(infos), wins + ok
        print(
            f"{task_id:22s} {ok:>4d}/{len(infos):<3d} {np.median([i['time_s'] for i in infos]):9.1f} "
            f"{np.median([i['path_length'] for i in infos]):7.1f} "
            f"{np.median([i['shortest_path_length'] for i in infos]):6.1f} {time.perf_counter() - t0:7.1f}"
        )
    print(f"{'all':22s} {wins:>4d}/{total}")


if __name__ == "__main__":
    main()
