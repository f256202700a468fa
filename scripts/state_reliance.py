"""What does a trained policy read? Swap one input across frames and measure how far the actions move.

    python scripts/state_reliance.py <checkpoint folder> <dataset root> [--frames 64] [--split test]

For ``--frames`` test-split frames, the policy's first action (normalised, same sampling noise) is
computed once as is, then with one input taken from another frame of the batch (a cyclic shift): each
state field of the authors' layout (names from the dataset's ``meta/modality.json``), both camera images,
the instruction. A large change means the policy reads that input. Why: a behaviour-cloning policy that
reads its last command (``pwm``) more than its cameras copies the command instead of looking — the
copycat / inertia problem — and in closed loop it never stops a turn. The last row is the change from
the sampling noise alone (another seed), the floor below which a change means nothing.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import torch  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("data")
    ap.add_argument("--frames", type=int, default=64)
    ap.add_argument("--split", default="test")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    from u0 import load_policy
    from u0.training.data import open_dataset
    from u0.training.frame_cache import attach_frame_cache

    policy = load_policy(args.checkpoint).eval()
    ds = attach_frame_cache(open_dataset(args.data, policy, split=args.split))
    n = min(args.frames, len(ds))
    idx = torch.randperm(len(ds), generator=torch.Generator().manual_seed(0))[:n].tolist()
    batch = torch.utils.data.default_collate([ds[i] for i in idx])
    shift = torch.roll(torch.arange(n), 1)
    modality = json.loads((Path(args.data) / "meta" / "modality.json").read_text())
    fields = {k: (v["start"], v["end"]) for k, v in modality["state"].items()}

    def first_action(b, seed=0):
        with torch.inference_mode():
            out = policy.sample_actions(b, generator=torch.Generator().manual_seed(seed))
        return out[:, 0, : batch["action"].shape[-1]]

    base = first_action(batch)

    def moved(change) -> float:
        b = dict(batch)
        change(b)
        return (first_action(b) - base).abs().mean().item()

    def state_field(lo, hi):
        def change(b):
            s = b["observation.state"].clone()
            s[:, lo:hi] = s[shift, lo:hi]
            b["observation.state"] = s

        return change

    def images(b):
        for k in [k for k in b if k.startswith("observation.images.")]:
            b[k] = b[k][shift]

    def instruction(b):
        b["task"] = [b["task"][i] for i in shift.tolist()]

    rows = [(f"state.{k} [{lo}:{hi}]", moved(state_field(lo, hi))) for k, (lo, hi) in fields.items()]
    rows += [("both camera images", moved(images)), ("instruction", moved(instruction))]
    rows.append(("(sampling noise alone: another seed)", (first_action(batch, 1) - base).abs().mean().item()))
    print(f"\n{args.checkpoint}: {n} {args.split} frames; mean |change| of the first action (normalised)\n")
    print("| input swapped across frames | mean abs change |\n|---|---|")
    for name, v in rows:
        print(f"| {name} | {v:.4f} |")


if __name__ == "__main__":
    main()
