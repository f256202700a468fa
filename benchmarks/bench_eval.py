"""Closed-loop throughput of sim_eval: trials per hour per worker, and where the wall time goes.

    .venv/bin/python benchmarks/bench_eval.py [--tasks A,B] [--trials 1] [--image-size 128] [--max-steps 300]

Runs in one process (one worker) for the expert and for a tiny random-init U0 (≈0.8M parameters, u0's
tiny backbone; chunk mode), with the loop's own timers: ``physics`` = env.reset/step minus camera
rendering, ``render`` = ``sim.render_cameras``, ``infer`` = the policy's calls (the expert's planning for
the expert), ``video`` = mp4 composing/encoding (only with --videos). A failing policy runs to the task's
time limit, so the tiny policy's trials are capped at --max-steps and its full-length rate is projected
from its measured per-step cost (``trials/h @limit``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim_eval.config import EvalConfig  # noqa: E402
from sim_eval.protocol import build_jobs, select_tasks, usim_catalogue  # noqa: E402
from sim_eval.runner import TrialWorker  # noqa: E402

DEFAULT_TASKS = "GotoChargeStation,PickBlue-Factory,TransferRed-Shallow,FollowBoat"


def run(cfg: EvalConfig, tasks: str, trials: int, out: Path) -> list[dict]:
    jobs = build_jobs(select_tasks(tasks, usim_catalogue()), trials)
    worker = TrialWorker(cfg, out)
    try:
        return [worker.run(j) for j in jobs]
    finally:
        worker.close_env()


def row(name: str, records: list[dict], max_duration: dict[str, float]) -> list[str]:
    wall = sum(r["wall_s"] for r in records)
    steps = sum(r["steps"] for r in records)
    t = {k: sum(r["timing_s"].get(k, 0.0) for r in records) for k in ("sim", "env_render", "infer", "video")}
    physics = t["sim"] - t["env_render"]
    other = wall - t["sim"] - t["infer"] - t["video"]
    per_step = wall / max(steps, 1)
    limit_steps = statistics.mean(10 * max_duration[r["task_id"]] for r in records)
    succ = sum(r["success"] for r in records)
    share = [f"{100 * x / wall:.0f}%" for x in (physics, t["env_render"], t["infer"], t["video"], other)]
    return [
        name,
        str(len(records)),
        f"{succ}/{len(records)}",
        f"{statistics.median(r['duration_s'] for r in records):.1f}",
        f"{statistics.median(r['wall_s'] for r in records):.2f}",
        f"{1000 * per_step:.1f}",
        f"{3600 * len(records) / wall:.0f}",
        f"{3600 / (per_step * limit_steps):.0f}",
        *share,
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tasks", default=DEFAULT_TASKS)
    ap.add_argument("--trials", type=int, default=1)
    ap.add_argument("--image-size", type=int, default=128)
    ap.add_argument("--max-steps", type=int, default=300, help="cap for the tiny policy's trials")
    ap.add_argument("--videos", action="store_true", help="also record each first trial (video share)")
    args = ap.parse_args()

    import usim

    max_duration = {t: usim.get_task(t).max_duration_s for t in args.tasks.split(",")}
    base = EvalConfig(policy="expert", env={"image_size": args.image_size}, videos=1 if args.videos else 0)
    with tempfile.TemporaryDirectory() as tmp:
        from sim_eval.testing import tiny_u0_checkpoint

        tiny_u0_checkpoint(Path(tmp) / "tiny_u0")
        rows = [
            row("expert", run(base, args.tasks, args.trials, Path(tmp) / "e"), max_duration),
            row(
                "tiny U0 (chunk)",
                run(
                    replace(base, policy=str(Path(tmp) / "tiny_u0"), max_steps=args.max_steps),
                    args.tasks,
                    args.trials,
                    Path(tmp) / "t",
                ),
                max_duration,
            ),
        ]
    head = [
        "policy",
        "trials",
        "SR",
        "sim s/trial (med)",
        "wall s/trial (med)",
        "wall ms/step",
        "trials/h/worker",
        "trials/h @limit",
        "physics",
        "render",
        "infer",
        "video",
        "other",
    ]
    print(f"tasks: {args.tasks}; image {args.image_size}px; 1 worker; cpu count {os.cpu_count()}")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        print("| " + " | ".join(r) + " |")


if __name__ == "__main__":
    main()
