"""Offline evaluation: APE (action prediction error) on a dataset split, by category, as the paper's table.

    python -m sim_eval.offline policy=<checkpoint dir> data.root=<dataset dir> split=test [out=...]

APE of one frame = mean squared error between the predicted and the labelled 16-step action chunk, both
normalised with the *policy's own* normaliser (min-max to [-1, 1] for U0 and GR00T), over the chunk steps
that lie inside the episode (LeRobot's ``action_is_pad`` masks the rest). A category's APE is the mean over
its frames; the overall APE is the mean over all frames (frame-weighted: the paper's overall 0.0359 is its
category APEs weighted by the test set's frame shares). When the policy has a CAP head, the CAP target
error is reported too (normalised MSE, position error in m, mean absolute angle error in rad).
"""

from __future__ import annotations

import inspect
import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .config import ConfigError, OfflineConfig, parse_overrides
from .protocol import CATEGORIES
from .results import dump_json, write_atomic

TARGET_KEY = "observation.target_pose"


def frame_ape(pred: torch.Tensor, label: torch.Tensor, is_pad: torch.Tensor | None) -> torch.Tensor:
    """(B, H, D) normalised predictions and labels, (B, H) padding mask -> (B,) per-frame MSE."""
    if pred.shape != label.shape:
        raise ValueError(f"prediction {tuple(pred.shape)} and label {tuple(label.shape)} differ")
    sq = (pred.float() - label.float()) ** 2
    valid = torch.ones(sq.shape[:2], dtype=sq.dtype, device=sq.device)
    if is_pad is not None:
        valid = (~is_pad.bool()).to(sq.dtype)
    per_step = sq.mean(dim=-1) * valid
    return per_step.sum(dim=1) / valid.sum(dim=1).clamp(min=1.0)


def _wrap(angle: torch.Tensor) -> torch.Tensor:
    return torch.remainder(angle + math.pi, 2 * math.pi) - math.pi


def read_split(root: Path, split: str) -> list[int]:
    path = root / "meta" / "split.json"
    if not path.exists():
        raise ConfigError(f"{root} has no meta/split.json (is it a USIM dataset?)")
    splits = json.loads(path.read_text())
    if split not in splits:
        raise ConfigError(f"unknown split {split!r}; the dataset has: {', '.join(splits)}")
    return [int(e) for e in splits[split]]


def read_episode_categories(root: Path) -> dict[int, dict[str, Any]]:
    path = root / "meta" / "usim_episodes.jsonl"
    if not path.exists():
        raise ConfigError(f"{root} has no meta/usim_episodes.jsonl (task id and category per episode)")
    out = {}
    for line in path.read_text().splitlines():
        if line.strip():
            rec = json.loads(line)
            out[int(rec["episode_index"])] = rec
    return out


def _frame_subset(n: int, stride: int, max_frames: int) -> list[int]:
    idx = list(range(0, n, max(1, stride)))
    if max_frames and len(idx) > max_frames:  # evenly spaced: deterministic and covers every episode
        pick = np.linspace(0, len(idx) - 1, max_frames).round().astype(int)
        idx = [idx[i] for i in np.unique(pick)]
    return idx


def _to_device(batch: Mapping[str, Any], device: torch.device) -> dict[str, Any]:
    return {k: (v.to(device) if isinstance(v, torch.Tensor) else v) for k, v in batch.items()}


def evaluate_offline(
    policy: Any,
    root: str | Path,
    split: str = "test",
    batch_size: int = 32,
    max_frames: int = 0,
    frame_stride: int = 1,
    num_workers: int = 0,
    seed: int = 0,
    log=None,
) -> dict[str, Any]:
    """APE (and CAP error) of ``policy`` on ``split`` of the USIM dataset at ``root``."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    for need in ("sample_actions", "normalizer", "delta_timestamps"):
        if not hasattr(policy, need):
            raise TypeError(
                f"offline APE needs a u0 BasePolicy (missing {need!r}); got {type(policy).__name__}"
            )
    root = Path(root)
    episodes = read_split(root, split)
    meta = read_episode_categories(root)
    info = json.loads((root / "meta" / "info.json").read_text())
    fps = float(info["fps"])
    action_key = getattr(policy, "action_key", "action")
    ds = LeRobotDataset(
        f"usim/{root.name}", root=root, episodes=episodes, delta_timestamps=policy.delta_timestamps(fps)
    )
    subset = torch.utils.data.Subset(ds, _frame_subset(len(ds), frame_stride, max_frames))
    loader = torch.utils.data.DataLoader(
        subset, batch_size=batch_size, shuffle=False, num_workers=num_workers
    )
    wants_target = "return_target" in inspect.signature(policy.sample_actions).parameters
    has_cap = wants_target and getattr(policy, "cap", None) is not None
    target_key = getattr(getattr(policy, "config", None), "target_key", TARGET_KEY)
    device = next(policy.parameters()).device if hasattr(policy, "parameters") else torch.device("cpu")
    policy.eval()
    generator = torch.Generator().manual_seed(seed)  # the flow's noise: fixed, so APE reproduces

    ape: list[torch.Tensor] = []
    cats: list[str] = []
    cap_mse: list[torch.Tensor] = []
    cap_pos: list[torch.Tensor] = []
    cap_rot: list[torch.Tensor] = []
    t0 = time.perf_counter()
    with torch.no_grad():
        for i, batch in enumerate(loader):
            batch = _to_device(batch, device)
            if has_cap:
                pred, target = policy.sample_actions(batch, generator=generator, return_target=True)
            else:
                pred, target = policy.sample_actions(batch, generator=generator), None
            label = policy.normalizer.normalize(action_key, batch[action_key].float())
            pad = batch.get(f"{action_key}_is_pad")
            ape.append(frame_ape(pred[..., : label.shape[-1]].float(), label, pad).cpu())
            cats += [meta[int(e)]["category"] for e in batch["episode_index"]]
            if target is not None and target_key in batch:
                true = batch[target_key].float()
                cap_mse.append(
                    ((target.float() - policy.normalizer.normalize(target_key, true)) ** 2).mean(-1).cpu()
                )
                phys = policy.normalizer.unnormalize(target_key, target.float())
                cap_pos.append(torch.linalg.norm(phys[:, :3] - true[:, :3], dim=-1).cpu())
                cap_rot.append(_wrap(phys[:, 3:6] - true[:, 3:6]).abs().mean(-1).cpu())
            if log is not None and i % 20 == 0:
                log(f"offline: batch {i + 1}/{len(loader)}")
    all_ape = torch.cat(ape).numpy() if ape else np.zeros(0)
    cat_arr = np.array(cats)

    def group(mask: np.ndarray) -> dict[str, Any]:
        out: dict[str, Any] = {
            "frames": int(mask.sum()),
            "ape": float(all_ape[mask].mean()) if mask.any() else None,
        }
        if cap_mse:
            for name, vals in (
                ("cap_mse", cap_mse),
                ("cap_pos_err_m", cap_pos),
                ("cap_rot_err_rad", cap_rot),
            ):
                v = torch.cat(vals).numpy()
                out[name] = float(v[mask].mean()) if mask.any() else None
        return out

    return {
        "split": split,
        "episodes": len(episodes),
        "frames": int(len(all_ape)),
        "has_cap": bool(cap_mse),
        "by_category": {c: group(cat_arr == c) for c in CATEGORIES if (cat_arr == c).any()},
        "overall": group(np.ones(len(all_ape), bool)),
        "wall_s": time.perf_counter() - t0,
    }


def offline_table(runs: Sequence[tuple[str, Mapping[str, Any]]]) -> str:
    """The paper's offline table: Model | Navigation | Grasping | Transport | Tracking | Overall (APE)."""
    order = ("navigation", "grasping", "transport", "tracking")
    head = "| Model | Navigation | Grasping | Transport | Tracking | Overall |"
    lines = [head, "|---|---|---|---|---|---|"]

    def cell(m: Mapping[str, Any] | None, key: str, fmt: str = "{:.4f}") -> str:
        return fmt.format(m[key]) if m and m.get(key) is not None else "--"

    for name, r in runs:
        cells = [cell(r["by_category"].get(c), "ape") for c in order] + [cell(r["overall"], "ape")]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    cap_runs = [(n, r) for n, r in runs if r.get("has_cap")]
    if cap_runs:
        lines += ["", "CAP target error (normalised MSE / position m / angle rad):", "", head, lines[1]]
        for name, r in cap_runs:
            cells = []
            for m in [r["by_category"].get(c) for c in order] + [r["overall"]]:
                pos, rot = cell(m, "cap_pos_err_m", "{:.3f}"), cell(m, "cap_rot_err_rad", "{:.3f}")
                cells.append(f"{cell(m, 'cap_mse')} / {pos} / {rot}")
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    from .policies import _load_checkpoint, policy_name

    try:
        cfg = parse_overrides(OfflineConfig, sys.argv[1:] if argv is None else argv)
        if not Path(cfg.policy).is_dir():
            raise ConfigError(f"policy={cfg.policy!r} must be a checkpoint folder")
        policy = _load_checkpoint(cfg.policy, cfg.device)
        result = evaluate_offline(
            policy,
            cfg.data["root"],
            cfg.split,
            batch_size=cfg.batch_size,
            max_frames=cfg.max_frames,
            frame_stride=cfg.frame_stride,
            num_workers=cfg.num_workers,
            log=lambda s: print(s, file=sys.stderr, flush=True),
        )
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    name = policy_name(cfg.policy)
    out = Path(cfg.out or f"results/{name}_offline")
    result["policy"] = cfg.policy
    result["data_root"] = str(cfg.data["root"])
    write_atomic(out / "offline.json", dump_json(result))
    write_atomic(
        out / "offline.md", f"# Offline APE ({cfg.split} split)\n\n" + offline_table([(name, result)])
    )
    print(offline_table([(name, result)]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
