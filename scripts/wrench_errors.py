"""Which body axis a policy's thrust misses on: its commands against the expert's, as wrenches.

    python scripts/wrench_errors.py <policy> <task> [--trials 4] [--steps 120] [--every 10] [--samples 1]
                                    [--no-cameras]

``<policy>`` is what sim_eval's ``policy=`` takes (a checkpoint folder, ``expert``, ``random``). The
expert (noise off) drives the protocol's trials (``plan_jobs``: seeds and instructions), so every query
is at a state the expert visits; every ``--every`` control steps the policy's first action is asked for
as well. Both sets of eight thruster commands go through the simulator's own thrust allocation
(``ThrustAllocator.wrench``) to a body wrench X Y Z (N) and K M N (N·m). Printed per axis: the expert's
mean |wrench|, the policy's mean |error|, and their correlation. Why: the action is eight PWM values,
but the vehicle answers to their sum on each axis; an error that is small on every thruster can add up
on one axis, and on yaw, which has no linear damping (``RobotParams``), a steady moment N keeps the
vehicle turning at sqrt(|N| / N_r|r|) rad/s, printed as ``yaw_rate_deg_s``.

``--samples K`` asks K times at each queried state, with K different sampling seeds (the first is the one
sim_eval's loop would use), and adds ``spread`` (per axis, the mean over states of the standard deviation
across the K answers) and ``mean_of_samples`` (the axis table of the K answers' mean). Why: a generative
policy's error at a state is its mean's error plus its sampling spread; where the spread is as large as the
error, the miss is the sampler's noise, not a wrong mean.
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

AXES = ("X", "Y", "Z", "K", "M", "N")


def first_action(policy, obs: dict, info: dict, seed: int) -> np.ndarray:
    """The policy's first action at this state, asked the way sim_eval's loop asks it."""
    from sim_eval.policies import ACTION_DIM, predict_seeded

    if getattr(policy, "needs_ground_truth", False):
        return np.asarray(policy.act(obs, info), np.float32)
    return np.asarray(predict_seeded(policy, obs, seed), np.float32).reshape(-1, ACTION_DIM)[0]


def axis_table(expert: np.ndarray, policy: np.ndarray, yaw_quadratic_damping: float) -> dict[str, dict]:
    """Per axis: the expert's mean |w|, the mean |policy - expert| and the correlation (None if either
    side is constant), from (n, 6) wrenches; the yaw row adds the yaw rate its mean |error| sustains."""
    out: dict[str, dict] = {}
    for k, axis in enumerate(AXES):
        e, p = expert[:, k], policy[:, k]
        corr = None
        if len(e) > 1 and np.std(e) > 1e-9 and np.std(p) > 1e-9:
            corr = round(float(np.corrcoef(e, p)[0, 1]), 3)
        out[axis] = {
            "expert_abs": round(float(np.mean(np.abs(e))), 4),
            "error_abs": round(float(np.mean(np.abs(p - e))), 4),
            "corr": corr,
        }
    n_err = out["N"]["error_abs"]
    out["N"]["yaw_rate_deg_s"] = round(float(np.degrees(np.sqrt(n_err / yaw_quadratic_damping))), 2)
    return out


def start_expert_trial(env, job):
    """Reset ``env`` to sim_eval's trial ``job`` (seed, instruction) with the task's noise-free expert."""
    from usim.experts import make_expert

    options = {"instruction": job.instruction} if job.instruction else None
    obs, info = env.reset(seed=job.seed, options=options)
    expert = make_expert(env, noise=False, seed=job.seed)
    expert.reset(obs, info)
    return obs, info, expert


SAMPLE_SEED_STRIDE = 100_003  # sampling seeds of the extra answers: seed + j * stride, j = 1 .. K-1


def replay(
    policy_spec: str,
    task: str,
    trials: int,
    steps: int,
    every: int,
    image_size: int,
    cameras: bool,
    samples: int = 1,
) -> dict:
    from sim_eval.config import EvalConfig
    from sim_eval.runner import TrialWorker, plan_jobs
    from usim.robot.allocation import ThrustAllocator
    from usim.robot.params import QUADRATIC_DAMPING
    from usim.sensors.layout import ACTION_FIELDS

    pwm = ACTION_FIELDS["pwm"]
    cfg = EvalConfig(
        policy=policy_spec, tasks=task, trials=trials, env={"image_size": image_size, "cameras": cameras}
    )
    jobs, _ = plan_jobs(cfg)
    worker = TrialWorker(cfg, Path("."))
    env = worker.env_for(task)
    policy = worker.policy
    if samples > 1 and getattr(policy, "needs_ground_truth", False):
        worker.close_env()
        raise ValueError(
            f"--samples {samples}: {policy_spec!r} re-plans from the true state at every call, so asking it "
            "again is not another sample; use --samples 1"
        )
    allocation = ThrustAllocator()
    wrench = lambda a: allocation.wrench(np.asarray(a)[pwm])  # noqa: E731
    expert_w, policy_w, mean_w, spread = [], [], [], []
    try:
        for job in jobs:
            obs, info, expert = start_expert_trial(env, job)
            policy.reset()
            if hasattr(policy, "begin_trial"):
                policy.begin_trial(env, obs, info, job.seed)
            for k in range(steps):
                label, executed = expert.act(obs, info)
                if k % every == 0:
                    expert_w.append(wrench(label))
                    seed = job.seed + k
                    answers = np.array(
                        [
                            wrench(first_action(policy, obs, info, seed + j * SAMPLE_SEED_STRIDE))
                            for j in range(samples)
                        ]
                    )
                    policy_w.append(answers[0])
                    mean_w.append(answers.mean(axis=0))
                    spread.append(answers.std(axis=0))
                obs, _r, terminated, truncated, info = env.step(executed)
                if terminated or truncated:
                    break
    finally:
        worker.close_env()
    yaw_damping = float(QUADRATIC_DAMPING[5])
    table = axis_table(np.array(expert_w), np.array(policy_w), yaw_damping)
    out = {"policy": policy_spec, "task": task, "queries": len(expert_w), "axes": table}
    if samples > 1:
        out["samples"] = samples
        out["spread"] = dict(zip(AXES, np.round(np.mean(spread, axis=0), 4).tolist(), strict=True))
        out["mean_of_samples"] = axis_table(np.array(expert_w), np.array(mean_w), yaw_damping)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy")
    ap.add_argument("task")
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--steps", type=int, default=120, help="control steps of each expert rollout")
    ap.add_argument("--every", type=int, default=10, help="query the policy every this many steps")
    ap.add_argument("--samples", type=int, default=1, help="answers per queried state (sampling spread)")
    ap.add_argument("--image-size", type=int, default=64)
    ap.add_argument("--no-cameras", action="store_true", help="state-only policies (expert, random)")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    if min(args.every, args.steps, args.trials, args.samples) < 1:
        ap.error("--trials, --steps, --every and --samples must be at least 1")
    import torch

    torch.set_num_threads(args.threads)
    try:
        result = replay(
            args.policy,
            args.task,
            args.trials,
            args.steps,
            args.every,
            args.image_size,
            not args.no_cameras,
            args.samples,
        )
    except ValueError as err:
        ap.error(str(err))
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
