"""Closed-loop evaluation throughput per study model: ms per inference, env ms per step, trials per hour.

    .venv/bin/python benchmarks/bench_eval.py [--models u0_tiny,...] [--steps 200] [--image-size 64]

Each study recipe is built random-init (``baselines.testing.tiny_policy``, as the tests do), saved as a
checkpoint and opened again the way sim_eval opens any checkpoint (``sim_eval.policies.build_policy``),
with one torch thread in this one process. It then drives the real USIM env (GotoChargeStation, cameras
on, the study's 64 px) through ``sim_eval.loops.run_trial`` in its paper control loop (``mode=auto``:
chunk, receding or async), in ``receding`` and in ``ensemble``, for a prefix of ``--steps`` control steps
after an untimed 5-step warm-up. A random-init policy fails, and a failed trial runs to the task's time
limit (180 s = 1800 steps at 10 Hz), so ``trials/h`` is extrapolated from the prefix:
``3600 / (reset + 1800 x wall per step)``. A trial that ends early (e.g. the vehicle leaves the work area)
is still timed per step and marked. ``infer ms`` is the median of the policy's calls; ``env ms`` the mean
of ``env.step`` alone (physics + rendering; rendering also apart). A second table times one policy call
with and without ``torch.inference_mode`` (sim_eval's speed-up). Prints the machine load before and after.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

RECIPES = ("u0_tiny", "u0_tiny_no_cap", "groot_n15_tiny", "pi05_tiny", "openvla_tiny", "openvla_oft_tiny")
TASK = "GotoChargeStation"
WARMUP_STEPS = 5


class TimedPolicy:
    """The policy interface, passed through, with the wall time of every ``predict_action_chunk``."""

    def __init__(self, policy):
        self.policy = policy
        self.calls: list[float] = []

    def __getattr__(self, name):
        return getattr(self.policy, name)

    def reset(self) -> None:
        self.policy.reset()

    def predict_action_chunk(self, obs, seed=None):
        t0 = time.perf_counter()
        try:
            return self.policy.predict_action_chunk(obs, seed=seed)
        finally:
            self.calls.append(time.perf_counter() - t0)


class TimedEnv:
    """The env, passed through, with the wall time of ``reset`` and of every ``step``."""

    def __init__(self, env):
        self.env, self.unwrapped = env, env.unwrapped
        self.reset_s, self.steps, self.render_after_reset = 0.0, [], 0.0

    def reset(self, **kw):
        t0 = time.perf_counter()
        try:
            return self.env.reset(**kw)
        finally:
            self.reset_s = time.perf_counter() - t0
            self.render_after_reset = self.unwrapped.timing.get("render", 0.0)

    def step(self, action):
        t0 = time.perf_counter()
        try:
            return self.env.step(action)
        finally:
            self.steps.append(time.perf_counter() - t0)


def load(uptime: bool = True) -> str:
    out = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    return out.split("load average:")[-1].strip() if uptime else out


def measure(env, policy, mode: str, steps: int, limit_steps: int) -> dict:
    from sim_eval.loops import LoopSettings, run_trial
    from sim_eval.protocol import TrialJob
    from usim.seeds import eval_seed

    job = TrialJob(TASK, "navigation", 0, eval_seed(TASK, 0))
    run_trial(env.env, policy.policy, job, LoopSettings(mode=mode, max_steps=WARMUP_STEPS))  # warm-up
    policy.calls.clear()
    env.steps.clear()
    rec = run_trial(env, policy, job, LoopSettings(mode=mode, max_steps=steps))
    n = max(1, rec["steps"])
    per_step = (rec["wall_s"] - env.reset_s) / n
    return {
        "mode": rec["mode"],
        "steps": rec["steps"],
        "failure": rec["failure"],
        "infer_ms": 1000 * statistics.median(policy.calls) if policy.calls else float("nan"),
        "inferences": len(policy.calls),
        "env_ms": 1000 * statistics.mean(env.steps),
        "render_ms": 1000 * (env.unwrapped.timing["render"] - env.render_after_reset) / n,
        "step_ms": 1000 * per_step,
        "trials_h": 3600 / (env.reset_s + limit_steps * per_step),
    }


def inference_mode_ab(policy, obs, calls: int) -> tuple[float, float]:
    """Median ms of the same seeded call with autograd's bookkeeping on (sim_eval before it used
    ``torch.inference_mode``) and through ``predict_seeded`` (now), interleaved; the chunks must agree."""
    import numpy as np
    import torch

    from sim_eval.policies import predict_seeded

    plain, fast = [], []
    for i in range(calls + 2):
        t0 = time.perf_counter()
        with torch.inference_mode(False):
            a = policy.predict_action_chunk(obs, seed=i)
        t1 = time.perf_counter()
        b = predict_seeded(policy, obs, i)
        t2 = time.perf_counter()
        if not np.array_equal(a, b):
            raise AssertionError("inference_mode changed the chunk")
        if i >= 2:  # the first two are warm-up
            plain.append(t1 - t0)
            fast.append(t2 - t1)
    return 1000 * statistics.median(plain), 1000 * statistics.median(fast)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--models", default=",".join(RECIPES))
    ap.add_argument("--steps", type=int, default=200, help="timed control steps per (model, loop)")
    ap.add_argument("--image-size", type=int, default=64)
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    ap.add_argument("--ab-calls", type=int, default=30, help="calls per side of the inference_mode A/B")
    args = ap.parse_args()

    import torch

    torch.set_num_threads(args.threads)
    import usim
    from baselines.testing import tiny_policy
    from sim_eval.loops import instrument_env, resolve_mode
    from sim_eval.policies import build_policy

    load_before = load(uptime=False)
    limit_steps = round(usim.get_task(TASK).max_duration_s / 0.1)
    env = TimedEnv(usim.make(TASK, image_size=args.image_size))
    instrument_env(env.env)
    rows = []
    t_start = time.perf_counter()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for recipe in args.models.split(","):
                tiny_policy(recipe).save_pretrained(Path(tmp) / recipe)
                policy = TimedPolicy(build_policy(str(Path(tmp) / recipe)))
                params = sum(p.numel() for p in policy.policy.parameters())
                paper = resolve_mode(policy.policy, "auto")
                modes = dict.fromkeys((paper, "receding", "ensemble"))  # pi0.5's paper loop is receding
                results = {m: measure(env, policy, m, args.steps, limit_steps) for m in modes}
                obs, _ = env.env.reset(seed=1)
                ab = inference_mode_ab(policy.policy, obs, args.ab_calls) if args.ab_calls else None
                rows.append((recipe, params, paper, results, ab))
                print(
                    f"  {recipe}: done ({time.perf_counter() - t_start:.0f} s)", file=sys.stderr, flush=True
                )
    finally:
        env.env.close()

    print(f"machine load before: {load_before}")
    print(f"machine load after:  {load(uptime=False)}")
    print(
        f"{TASK}, {args.image_size} px cameras on, {args.threads} torch thread(s), 1 process; "
        f"{args.steps} timed steps per row (after a {WARMUP_STEPS}-step warm-up), trials/h extrapolated "
        f"to a full-length failed trial ({limit_steps} steps); cpu count {os.cpu_count()}"
    )
    head = ["model", "params", "paper loop", "infer ms (median)", "env ms/step", "render ms/step"]
    for name in ("paper loop", "receding", "ensemble"):
        head += [f"{name} ms/step", f"{name} trials/h"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for recipe, params, paper, res, _ab in rows:
        p = res[paper]
        cells = [recipe, f"{params / 1e6:.2f}M", paper, f"{p['infer_ms']:.1f}", f"{p['env_ms']:.1f}"]
        cells.append(f"{p['render_ms']:.1f}")
        for r in (p, res["receding"], res["ensemble"]):
            mark = "" if r["failure"] == "max_steps" else f" (ended at step {r['steps']}: {r['failure']})"
            cells += [f"{r['step_ms']:.1f}{mark}", f"{r['trials_h']:.0f}"]
        print("| " + " | ".join(cells) + " |")

    if args.ab_calls:
        print(f"\nOne policy call on a {TASK} observation, median of {args.ab_calls} interleaved pairs:")
        print("| model | autograd on (before), ms | torch.inference_mode (after), ms | change |")
        print("|---|---|---|---|")
        for recipe, *_rest, (before, after) in rows:
            print(f"| {recipe} | {before:.1f} | {after:.1f} | {100 * (after - before) / before:+.0f}% |")


if __name__ == "__main__":
    main()
