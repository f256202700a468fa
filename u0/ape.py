"""Offline APE (paper Table III): MSE between predicted and ground-truth *normalised* action chunks on a
dataset split, averaged over frames per task category and overall. Works for any ``BasePolicy`` (it only
needs ``sample_actions`` and the policy's normaliser).

Every policy is scored in ONE normalisation — min-max to [-1, 1] from the dataset's own stats, the authors'
choice — whatever it trains with (q01-q99 for OpenVLA and pi0.5): predictions are un-normalised with the
policy's normaliser first, so the table compares families on equal terms."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import torch
from torch.utils.data import DataLoader, Subset

from u0.sensors.normalizer import Normalizer
from u0.training.data import dataset_stats, open_dataset, read_episode_meta, read_split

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
) -> dict:
    """{"per_category": {cat: ape}, "overall": ape, "frames": {cat: n}, "split": split}."""
    root = Path(root)
    episodes = episodes if episodes is not None else read_split(root, split)
    ds = open_dataset(root, policy, split=None, episodes=episodes, video_backend=video_backend)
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
    counts: dict[str, int] = defaultdict(int)
    generator = torch.Generator().manual_seed(seed)
    key = policy.action_key
    shared = Normalizer.from_stats({key: "min_max"}, {key: dataset_stats(root)[key]})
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
        err = ((pred - gt) ** 2).mean(-1)  # (B, H)
        per_frame = (err * valid).sum(-1) / valid.sum(-1).clamp_min(1)
        for ep, value in zip(batch["episode_index"].tolist(), per_frame.tolist()):
            cat = categories.get(int(ep), "unknown")
            sums[cat] += value
            counts[cat] += 1
    policy.train(was_training)
    total = sum(counts.values())
    return {
        "split": split,
        "per_category": {c: sums[c] / counts[c] for c in counts},
        "overall": sum(sums.values()) / total if total else float("nan"),
        "frames": dict(counts),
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
    (run_dir / "ape.md").write_text(f"# Offline APE ({result['split']} split)\n\n" + ape_table(result, model))
