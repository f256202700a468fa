"""Where does a policy miss the goal? Replay a task's evaluation trials and split the goal error.

    python scripts/goal_errors.py <policy> <task> [--trials 8] [--image-size 64] [--no-cameras]

``<policy>`` is what sim_eval's ``policy=`` takes (a checkpoint folder, ``expert``, ``random``). The trials
are sim_eval's own (``plan_jobs``: the protocol's seeds and instructions) in the policy's paper loop, so
a trial's end matches its ``trials.jsonl`` record. For each trial it prints one JSON line: the success,
the closest approach to the goal and the end, each split into the horizontal and the vertical part of
the goal offset in the robot frame (``info["target_pose"]``), and the depth reached. Why: a navigation
miss can be a wrong depth (the instruction's number not read) or a wrong place (the approach not
finished); the two call for different levers.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402


def goal_split(offset) -> dict[str, float]:
    """The robot-frame goal offset (x, y, z, ...) as its horizontal and vertical parts, in metres."""
    return {"h": round(float(np.hypot(offset[0], offset[1])), 3), "z": round(float(offset[2]), 3)}


def replay(policy_spec: str, task: str, trials: int, image_size: int, cameras: bool) -> list[dict]:
    from sim_eval.config import EvalConfig
    from sim_eval.loops import run_trial
    from sim_eval.runner import TrialWorker, plan_jobs
    from usim.sensors.layout import STATE_FIELDS

    pressure = STATE_FIELDS["pressure"].start  # the pressure sensor's depth, m (what the policy reads)
    cfg = EvalConfig(
        policy=policy_spec, tasks=task, trials=trials, env={"image_size": image_size, "cameras": cameras}
    )
    jobs, _ = plan_jobs(cfg)
    worker = TrialWorker(cfg, Path("."))  # sim_eval's own policy, env and loop settings (no videos here)
    env = worker.env_for(task)
    rows = []
    try:
        for job in jobs:
            trace: list[tuple[np.ndarray, float, float]] = []

            def sink(obs, info, trace=trace):
                depth = float(obs["observation.state"][pressure])
                trace.append((np.asarray(info["target_pose"]), float(info["distance_to_target"]), depth))

            record = run_trial(env, worker.policy, job, worker.settings, frame_sink=sink)
            closest = min(range(len(trace)), key=lambda k: trace[k][1])
            rows.append(
                {
                    "task_id": job.task_id,
                    "trial": job.trial,
                    "success": record["success"],
                    "failure": record["failure"],
                    "instruction": record["instruction"],
                    "closest_distance": round(float(trace[closest][1]), 3),
                    "closest": goal_split(trace[closest][0]),
                    "final_distance": round(float(trace[-1][1]), 3),
                    "final": goal_split(trace[-1][0]),
                    "final_depth": round(trace[-1][2], 3),
                }
            )
    finally:
        worker.close_env()
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy")
    ap.add_argument("task")
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--image-size", type=int, default=64)
    ap.add_argument("--no-cameras", action="store_true", help="state-only policies (expert, random)")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    for row in replay(args.policy, args.task, args.trials, args.image_size, not args.no_cameras):
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
