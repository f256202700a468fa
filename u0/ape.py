"""Offline APE (paper Table III): MSE between predicted and ground-truth *normalised* action chunks on a
dataset split, averaged over frames per task category and overall. Works for any ``BasePolicy`` (it only
needs ``sample_actions`` and the policy's normaliser).

Every policy is scored in ONE normalisation — min-max to [-1, 1] from the train split's stats (never the
test split's), the authors' choice — whatever it trains with (q01-q99 for OpenVLA and pi0.5): predictions
are un-normalised with the policy's normaliser first.

Two horizons: ``overall``/``per_category`` is the chunk APE over the policy's own predicted horizon (16 steps
for the chunk models, 1 for OpenVLA), what the paper's Table III reports; ``first_action`` is the APE of the
first predicted action only, the same horizon for every family and so the number to compare across them."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import torch
from torch.utils.data import DataLoader, Subset

from u0.sensors.normalizer import Normalizer
from u0.training.data import open_dataset, read_episode_meta, read_split, split_stats

CATEGORY_COLUMNS = ("navigation", "grasping", "transport", "tracking")


@torch.no_grad()
def offline_ape(
    policy,
    root: str | Path,
    split: str = "test",
    batch_size: int = 32,
    frame_stride: int = 1,
    max_frames: int | None = None,
    seed: int = 0,
    num_workers: int = 0,
    video_backend: str = "pyav",
    episodes: list[int] | None = None,
    frame_cache: bool = False,
) -> dict:
    """{"per_category": {cat: ape}, "overall": ape, "frames": {cat: n}, "split": split, "horizon": H,
    "first_action": {"per_category": ..., "overall": ...}} (see the module docstring for the two horizons)."""
    root = Path(root)
    episodes = episodes if episodes is not None else read_split(root, split)
    ds = open_dataset(root, policy, split=None, episodes=episodes, video_backend=video_backend)
    if frame_cache:  # the decoded-frame cache training built (bit-identical frames, no second decode)
        from u0.training.frame_cache import attach_frame_cache

        attach_frame_cache(ds)
    indices = list(range(0, len(ds), frame_stride))
    if max_frames is not None:
        indices = indices[:max_frames]
    loader = DataLoader(
        Subset(ds, indices),
        batch_size=batch_size,
        num_workers=num_workers,
        multiprocessing_context="forkserver" if num_workers > 0 else None,
    )
    categories = {i: r.get("category", "unknown") for i, r in read_episode_meta(root).items()}
    was_training = policy.training
    policy.eval()
    sums: dict[str, float] = defaultdict(float)
    first: dict[str, float] = defaultdict(float)
    counts: dict[str, int] = defaultdict(int)
    horizon = 0
    generator = torch.Generator().manual_seed(seed)
    key = policy.action_key
    shared = Normalizer.from_stats({key: "min_max"}, {key: split_stats(root, "train")[key]})
    for batch in loader:
        gt_env = batch[key].float()
        pred = policy.sample_actions(batch, generator=generator).float().cpu()[..., : gt_env.shape[-1]]
        pred = shared.normalize(key, policy.normalizer.unnormalize(key, pred))
        gt = shared.normalize(key, gt_env)
        valid = (
            ~batch[f"{key}_is_pad"]
            if f"{key}_is_pad" in batch
            else torch.ones(gt.shape[:2], dtype=torch.bool)
        )
        h = min(pred.shape[1], gt.shape[1])  # the policy's own horizon
        horizon = max(horizon, h)
        pred, gt, valid = pred[:, :h], gt[:, :h], valid[:, :h]
        err = ((pred - gt) ** 2).mean(-1)  # (B, H)
        per_frame = (err * valid).sum(-1) / valid.sum(-1).clamp_min(1)
        for ep, value, value0 in zip(batch["episode_index"].tolist(), per_frame.tolist(), err[:, 0].tolist()):
            cat = categories.get(int(ep), "unknown")
            sums[cat] += value
            first[cat] += value0  # step 0 is the frame itself: never padding
            counts[cat] += 1
    policy.train(was_training)
    total = sum(counts.values())
    return {
        "split": split,
        "per_category": {c: sums[c] / counts[c] for c in counts},
        "overall": sum(sums.values()) / total if total else float("nan"),
        "frames": dict(counts),
        "horizon": horizon,
        "first_action": {
            "per_category": {c: first[c] / counts[c] for c in counts},
            "overall": sum(first.values()) / total if total else float("nan"),
        },
    }


def ape_table(result: dict, model: str = "U0", setting: str = "Fine-tuned") -> str:
    """Markdown in the paper's Table III layout (a missing category shows as '-')."""
    cells = [
        f"{result['per_category'][c]:.4f}" if c in result["per_category"] else "-" for c in CATEGORY_COLUMNS
    ]
    header = "| Model | Setting | Navigation | Grasping | Transport | Tracking | Overall |"
    rule = "|---|---|---|---|---|---|---|"
    row = f"| {model} | {setting} | " + " | ".join(cells) + f" | {result['overall']:.4f} |"
    return "\n".join([header, rule, row]) + "\n"


def write_ape(result: dict, run_dir: Path, model: str = "U0") -> None:
    run_dir = Path(run_dir)
    (run_dir / "ape.json").write_text(json.dumps(result, indent=2))
    first = {**result, **result.get("first_action", {})}
    (run_dir / "ape.md").write_text(
        f"# Offline APE ({result['split']} split)\n\nChunk APE over the predicted horizon "
        f"(H = {result.get('horizon', '?')}; the paper's Table III):\n\n"
        + ape_table(result, model)
        + "\nFirst-action APE (the same horizon for every family):\n\n"
        + ape_table(first, model)
    )
