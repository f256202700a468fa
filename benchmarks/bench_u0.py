"""U0 CPU figures: training samples/s for ``u0_tiny`` (with and without video decoding), peak memory,
and the latency of one 16-step chunk (K = 4 Euler steps) from a single observation.

On a shared machine wall-clock figures depend on the load (printed); CPU time per chunk / per sample
(process time) is the load-independent cost, and equals wall time on an idle core with ``--threads 1``.

    .venv/bin/python benchmarks/bench_u0.py [--threads 2] [--steps 20] [--image-size 128]

Prints a table of medians. Target (issue 5): <= 50 ms per chunk for u0_tiny on the CPU.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("WANDB_MODE", "offline")

import torch  # noqa: E402


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--image-size", type=int, default=128, help="camera size of the observations")
    ap.add_argument("--latency-runs", type=int, default=30)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    from u0.testing import policy_config, synthetic_observation, write_synthetic_dataset
    from u0.training.data import dataset_stats, open_dataset
    from u0.training.loop import build_policy

    rows: list[tuple[str, str]] = []
    with tempfile.TemporaryDirectory() as tmp:
        root = write_synthetic_dataset(
            Path(tmp) / "usim", num_episodes=4, episode_length=40, image_size=args.image_size
        )
        torch.manual_seed(0)
        policy = build_policy(policy_config("u0_tiny"), dataset_stats(root))
        n_params = sum(p.numel() for p in policy.parameters())
        ds = open_dataset(root, policy, split="train")
        loader = torch.utils.data.DataLoader(ds, batch_size=args.batch_size, shuffle=True, drop_last=True)
        opt = torch.optim.AdamW(policy.parameters(), lr=1e-4)

        def step(batch) -> None:
            loss, _ = policy(batch)
            loss.backward()
            opt.step()
            opt.zero_grad(set_to_none=True)

        policy.train()
        batches = iter(loader)
        fixed = next(batches)
        for _ in range(2):
            step(fixed)  # warm-up
        # compute only (one fixed batch)
        times, cpu_times = [], []
        for _ in range(args.steps):
            t, c = time.perf_counter(), time.process_time()
            step(fixed)
            times.append(time.perf_counter() - t)
            cpu_times.append(time.process_time() - c)
        compute_sps = args.batch_size / statistics.median(times)
        compute_cpu_sps = args.batch_size / statistics.median(cpu_times)
        # with pyav video decoding in the main process (num_workers=0)
        times = []
        for i in range(args.steps):
            t = time.perf_counter()
            try:
                batch = next(batches)
            except StopIteration:
                batches = iter(loader)
                batch = next(batches)
            step(batch)
            times.append(time.perf_counter() - t)
            if i == 0:
                times.pop()
        full_sps = args.batch_size / statistics.median(times)
        train_rss = _peak_rss_mb()

        policy.eval()
        obs = synthetic_observation(0, 5, image_size=args.image_size)
        for _ in range(3):
            policy.predict_action_chunk(obs)
        lat, cpu = [], []
        for i in range(args.latency_runs):
            t, c = time.perf_counter(), time.process_time()
            policy.predict_action_chunk(obs, seed=i)
            lat.append((time.perf_counter() - t) * 1000)
            cpu.append((time.process_time() - c) * 1000)
        lat.sort()

    rows += [
        ("u0_tiny parameters", f"{n_params / 1e6:.2f} M"),
        ("torch threads", str(args.threads)),
        (f"train samples/s, compute only (batch {args.batch_size})", f"{compute_sps:.1f}"),
        (f"train samples per CPU-second, compute only (batch {args.batch_size})", f"{compute_cpu_sps:.1f}"),
        (f"train samples/s, with pyav decoding ({args.image_size}px, 0 workers)", f"{full_sps:.1f}"),
        ("peak RSS after training (MB)", f"{train_rss:.0f}"),
        ("chunk latency median (ms, H=16, K=4, 1 obs)", f"{statistics.median(lat):.1f}"),
        ("chunk latency p90 (ms)", f"{lat[int(0.9 * (len(lat) - 1))]:.1f}"),
        (
            "chunk CPU time median (ms; = latency on an idle core with 1 thread)",
            f"{statistics.median(cpu):.1f}",
        ),
        (
            "target <= 50 ms per chunk (wall | CPU time)",
            f"{'met' if statistics.median(lat) <= 50 else 'not met'} | "
            f"{'met' if statistics.median(cpu) <= 50 else 'not met'}",
        ),
        ("load average (1 min) during the run", f"{os.getloadavg()[0]:.1f}"),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"{'metric':<{width}} | value")
    print(f"{'-' * width}-|------")
    for name, value in rows:
        print(f"{name:<{width}} | {value}")


if __name__ == "__main__":
    main()
