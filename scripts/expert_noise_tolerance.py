"""How much wrench noise a task tolerates when the controller has feedback: the noise-free expert drives,
and a random body wrench is added to its command, held for a policy's chunk and then redrawn.

    python scripts/expert_noise_tolerance.py <task> [--scales 0,0.5,1] [--std X,Y,Z,K,M,N]
                                             [--axes all|X,...] [--trials 8] [--hold 8] [--seed-base 1]

Each control step the expert's executed thruster commands go through the simulator's thrust allocation
(``ThrustAllocator.wrench``) to a body wrench; the noise n ~ N(0, scale * std) on the chosen axes (zero on
the others) is added and the sum mapped back to commands (``ThrustAllocator.commands``). ``--std`` is per
axis in N and N·m; the default is the preset's u0_tiny's mean |error| per axis measured by
``scripts/wrench_errors.py`` (FollowBoat; roll and pitch from GotoChargeStation), times sqrt(pi / 2), so a
scale of 1 is noise of the policy's size. Why: a policy's wrench errors are one cause of failure, its
missing feedback another; where the expert with the policy's noise still succeeds, the noise is not what
fails. Trials are sim_eval's (``plan_jobs``: seeds from ``--seed-base``, instructions), cameras off.
Prints one JSON line per scale.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from wrench_errors import start_expert_trial  # noqa: E402  (scripts/, next to this file)

AXES = ("X", "Y", "Z", "K", "M", "N")
POLICY_ERROR = (19.9, 6.6, 2.2, 0.15, 0.11, 0.29)  # mean |error|, N and N·m (docs/study/levers.md)
MEAN_ABS_TO_STD = float(np.sqrt(np.pi / 2))


def noisy_trials(task: str, scale: float, std: np.ndarray, trials: int, hold: int, seed_base: int) -> dict:
    from sim_eval.config import EvalConfig
    from sim_eval.runner import plan_jobs
    from usim import make
    from usim.robot.allocation import ThrustAllocator
    from usim.sensors.layout import ACTION_FIELDS

    pwm = ACTION_FIELDS["pwm"]
    allocation = ThrustAllocator()
    jobs, _ = plan_jobs(EvalConfig(policy="expert", tasks=task, trials=trials, seed_base=seed_base))
    env = make(task, cameras=False)
    outcomes = []
    try:
        for job in jobs:
            obs, info, expert = start_expert_trial(env, job)
            rng = np.random.default_rng([job.seed, 0x401])
            noise, steps, done = np.zeros(6), 0, False
            while not done:
                _label, executed = expert.act(obs, info)
                if steps % hold == 0:
                    noise = rng.normal(0.0, 1.0, 6) * scale * std
                action = np.array(executed, dtype=float)
                action[pwm] = allocation.commands(allocation.wrench(action[pwm]) + noise)
                obs, _r, terminated, truncated, info = env.step(action.astype(np.float32))
                steps += 1
                done = terminated or truncated
            outcomes.append({"seed": job.seed, "success": bool(info.get("success")), "steps": steps})
    finally:
        env.close()
    return {
        "task": task,
        "scale": scale,
        "std": [round(float(s), 4) for s in std],
        "hold": hold,
        "success": sum(o["success"] for o in outcomes),
        "trials": len(outcomes),
        "durations_s": [round(o["steps"] * float(env.unwrapped.control_dt), 1) for o in outcomes],
    }


def parse_std(text: str | None, axes: str) -> np.ndarray:
    std = (
        np.array([float(x) for x in text.split(",")]) if text else MEAN_ABS_TO_STD * np.asarray(POLICY_ERROR)
    )
    if std.shape != (6,) or np.any(std < 0):
        raise ValueError(f"--std needs six non-negative values ({','.join(AXES)}), got {text!r}")
    if axes != "all":
        chosen = axes.split(",")
        unknown = sorted(set(chosen) - set(AXES))
        if unknown:
            raise ValueError(f"--axes: unknown {unknown}; valid: all or a list of {', '.join(AXES)}")
        std = np.where([a in chosen for a in AXES], std, 0.0)
    return std


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("task")
    ap.add_argument("--scales", default="0,0.5,1", help="noise scales, comma-separated")
    ap.add_argument("--std", default=None, help="per-axis std at scale 1 (default: the policy's errors)")
    ap.add_argument("--axes", default="all", help="all, or the axes that get noise, e.g. N")
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--hold", type=int, default=8, help="control steps each noise draw is held")
    ap.add_argument("--seed-base", type=int, default=1, help="sim_eval's seed_base (0 = evaluation seeds)")
    args = ap.parse_args(argv)
    try:
        std = parse_std(args.std, args.axes)
        scales = [float(s) for s in args.scales.split(",")]
    except ValueError as err:
        ap.error(str(err))
    if args.trials < 1 or args.hold < 1 or args.seed_base < 0 or min(scales) < 0:
        ap.error("--trials and --hold must be at least 1, --seed-base and the scales at least 0")
    for scale in scales:
        print(
            json.dumps(noisy_trials(args.task, scale, std, args.trials, args.hold, args.seed_base)),
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
