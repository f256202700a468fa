"""CPU cost of the tiny baselines beside U0-tiny: training samples/s and per-call inference latency.

    .venv/bin/python benchmarks/bench_baselines.py [--rounds 10] [--batch 16] [--threads 2] [--recipes a,b]

Each policy is built from its recipe (random init) and fed the same in-memory batches of the synthetic
USIM episodes (32 px images resized by each model's processor; no video decoding, so the figures are the
model's own). ``train samples/s`` = batch / median time of one forward + backward + AdamW step;
``infer ms`` = median wall time of ``predict_action_chunk`` on one observation; policies are timed
round-robin after a warm-up;
``ms / action`` divides it by the actions executed per inference in the policy's natural control mode
(chunk: 16, receding and async: 1). Ratios are to U0-tiny in the same run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from baselines.testing import tiny_policy  # noqa: E402
from u0.testing import make_episode, synthetic_observation  # noqa: E402

RECIPES = ("u0_tiny", "u0_tiny_no_cap", "groot_n15_tiny", "pi05_tiny", "openvla_tiny", "openvla_oft_tiny")


def make_batch(size: int, horizon: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    eps = [make_episode(i, 24, 32) for i in range(2)]
    rows = [(e, int(t)) for e, t in zip(rng.choice(eps, size), rng.integers(0, 24, size))]

    def img(key):
        return torch.tensor(np.stack([getattr(e, key)[t] for e, t in rows])).permute(0, 3, 1, 2).float() / 255

    idx = [np.minimum(np.arange(t, t + horizon), 23) for _, t in rows]
    return {
        "observation.images.ego": img("ego"),
        "observation.images.wrist": img("wrist"),
        "observation.state": torch.tensor(np.stack([e.state[t] for e, t in rows])),
        "action": torch.tensor(np.stack([e.action[i] for (e, _), i in zip(rows, idx)])),
        "action_is_pad": torch.tensor(np.stack([np.arange(t, t + horizon) > 23 for _, t in rows])),
        "observation.target_pose": torch.tensor(np.stack([e.target_pose[t] for e, t in rows])),
        "task": [e.task for e, _ in rows],
    }


class Subject:
    """One policy under test with its optimiser, batch and observation."""

    def __init__(self, recipe: str, batch_size: int):
        self.recipe = recipe
        self.policy = tiny_policy(recipe)
        self.params = sum(p.numel() for p in self.policy.parameters())
        self.opt = torch.optim.AdamW([p for p in self.policy.parameters() if p.requires_grad], lr=1e-4)
        self.batch = make_batch(batch_size, self.policy.chunk_size)
        self.batch_size = batch_size
        self.obs = synthetic_observation(1, 5)
        self.train_s: list[float] = []
        self.infer_s: list[float] = []

    def train_step(self) -> float:
        self.policy.train()
        t0 = time.perf_counter()
        loss, _ = self.policy(self.batch)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        return time.perf_counter() - t0

    def infer(self, seed: int) -> float:
        self.policy.eval()
        t0 = time.perf_counter()
        self.policy.predict_action_chunk(self.obs, seed=seed)
        return time.perf_counter() - t0

    def row(self) -> dict:
        p = self.policy
        per_inference = {"chunk": p.n_action_steps}.get(p.control_mode, 1)
        infer_ms = 1000 * statistics.median(self.infer_s)
        return {
            "recipe": self.recipe,
            "mode": p.control_mode,
            "H": p.chunk_size,
            "params": self.params,
            "sps": self.batch_size / statistics.median(self.train_s),
            "infer_ms": infer_ms,
            "ms_per_action": infer_ms / per_inference,
        }


def measure(recipes: list[str], rounds: int, batch_size: int) -> list[dict]:
    """Round-robin: every round times one train step and one inference of every policy, so a change in
    the machine's load hits all of them alike (medians over rounds)."""
    subjects = [Subject(r, batch_size) for r in recipes]
    for s in subjects:  # warm-up: allocators, lazy inits, thread pools
        s.train_step()
        s.infer(0)
    for k in range(rounds):
        for s in subjects:
            s.train_s.append(s.train_step())
            s.infer_s.append(s.infer(k))
    return [s.row() for s in subjects]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--recipes", default=",".join(RECIPES))
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    rows = measure(args.recipes.split(","), args.rounds, args.batch)
    ref = next((r for r in rows if r["recipe"] == "u0_tiny"), rows[0])
    print(
        f"\nCPU ({os.cpu_count()} cores), torch threads={args.threads}, batch {args.batch}, medians of "
        f"{args.rounds} interleaved rounds (1 train step + 1 inference call per policy per round)\n"
    )
    head = (
        "| recipe | mode | H | params | train samples/s | x U0 | infer ms / call | x U0 "
        "| ms / executed action |"
    )
    print(head)
    print("|---" * 9 + "|")
    for r in rows:
        print(
            f"| {r['recipe']} | {r['mode']} | {r['H']} | {r['params'] / 1e6:.2f}M | {r['sps']:.1f} | "
            f"{r['sps'] / ref['sps']:.2f} | {r['infer_ms']:.1f} | {r['infer_ms'] / ref['infer_ms']:.2f} | "
            f"{r['ms_per_action']:.1f} |"
        )


if __name__ == "__main__":
    main()
