"""Task feasibility: the ground-truth experts run each task to termination; prints success, duration, path
and ℓ per task. ``python benchmarks/bench_usim_tasks.py [--seeds 11,12,13] [--no-noise] [--tasks ...]``
(cameras off: the experts steer by ground truth, so this measures the tasks, not the renderer).

``--starts N`` prints instead the start-distance tables of docs/usim_tasks.md over seeds 0..N-1 (resets
only: distances, ℓ, share of starts turned away from the target)."""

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


def start_tables(tasks: list[str], n: int) -> None:
    """Start distances per task over seeds 0..n-1 (env water, so the visibility-limited ranges apply)."""
    nav = [t for t in tasks if get_task(t).category in ("navigation", "transport")]
    grasp = [t for t in tasks if get_task(t).category in ("grasping", "transport")]
    print(
        "| task | r (m) | d min | d 5 % | d median | d max | ℓ min | turned away | all visible "
        "| reached at reset |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for t in nav:
        env = usim.env.make(t, cameras=False)
        task, sim = env.unwrapped.task, env.unwrapped.sim
        ds, ells, away, vis, reached = [], [], 0, True, 0
        for s in range(n):
            _, info = env.reset(seed=s)
            m = task.metrics(sim)
            if task.category == "transport":  # the carried leg: object rest → basket point
                d, r = float(np.linalg.norm(task.goal - task.rest_pos)), task.success_radius_m
            else:
                d, r = (
                    float(np.linalg.norm(task.waypoints(sim)[0] - info["robot_pos"])),
                    task.progress.radius(0),
                )
                reached += int(task.waypoint_index > 0)
            ds.append(d)
            ells.append(info["shortest_path_length"])
            away += int(not m["start_in_view"])
            vis &= bool(m["start_visible"])
        env.close()
        d = np.array(ds)
        print(
            f"| {t} | {r:.1f} | {d.min():.2f} | {np.percentile(d, 5):.2f} | {np.median(d):.2f} "
            f"| {d.max():.2f} | {min(ells):.2f} | {away / n:.0%} | {vis} | {reached} |"
        )
    print()
    print(
        "| task | start → object min | 5 % | median | max (m, horizontal) | height above object (m) "
        "| ℓ median | turned away | all visible |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for t in grasp:
        env = usim.env.make(t, cameras=False)
        task, sim = env.unwrapped.task, env.unwrapped.sim
        ds, hs, ells, away, vis = [], [], [], 0, True
        for s in range(n):
            _, info = env.reset(seed=s)
            pos, m = info["robot_pos"], task.metrics(sim)
            ds.append(float(np.linalg.norm((pos - task.rest_pos)[:2])))
            hs.append(float(pos[2] - task.rest_pos[2]))
            ells.append(info["shortest_path_length"])
            away += int(not m["start_in_view"])
            vis &= bool(m["start_visible"])
        env.close()
        d = np.array(ds)
        print(
            f"| {t} | {d.min():.2f} | {np.percentile(d, 5):.2f} | {np.median(d):.2f} | {d.max():.2f} "
            f"| {min(hs):.2f}–{max(hs):.2f} | {np.median(ells):.2f} | {away / n:.0%} | {vis} |"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", default="11,12,13")
    ap.add_argument("--no-noise", action="store_true")
    ap.add_argument("--tasks", nargs="*", default=None, help="task ids (default: the paper's twenty)")
    ap.add_argument("--starts", type=int, default=0, help="print the start tables over this many seeds")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    tasks = args.tasks or [t for t in PAPER_ORDER if t in list_tasks()]
    if args.starts:
        start_tables(tasks, args.starts)
        return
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
