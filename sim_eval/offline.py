"""Offline evaluation: APE (action prediction error) on a dataset split, by category, as the paper's table.

    python -m sim_eval.offline policy=<checkpoint dir> data.root=<dataset dir> split=test [out=...]
    python -m sim_eval.offline policy=lerobot:<pretrained_model folder> data.root=...   # e.g. lerobot's ACT

APE itself is ``u0.ape.offline_ape`` (one implementation, shared with training's final evaluation): the
MSE between predicted and labelled actions, both in one min-max normalisation fitted on the train split,
over the steps inside the episode (``action_is_pad`` masks the rest), averaged over frames per category
and overall (frame-weighted: the paper's overall 0.0359 is its category APEs weighted by the test set's
frame shares). Two horizons are reported: **first-action APE** (step 0 only: the same horizon for every
family, the number to compare OpenVLA with the chunk models) and **chunk APE** over the policy's own
horizon (16 steps for U0/GR00T/pi0.5, 1 for OpenVLA), which is what the paper's Table III prints. sim_eval
adds the CAP target error when the policy has a CAP head (a second pass over the same frames;
``cap=false`` skips it), and writes both tables.

Both passes read the camera frames from the dataset's decoded-frame cache when training has built one
(``frame_cache=auto``): the frames are bit-identical to the decoder's, so the numbers do not change, but
decoding video twice for every test frame dominated the stage (on a 910-episode study dataset, ~34K test
frames at stride 2, it took ~20 min of the 2-core machine).
"""

from __future__ import annotations

import inspect
import math
import sys
import time
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .config import ConfigError, OfflineConfig, parse_overrides
from .protocol import CATEGORIES
from .results import dump_json, write_atomic

TARGET_KEY = "observation.target_pose"


def _wrap(angle: torch.Tensor) -> torch.Tensor:
    return torch.remainder(angle + math.pi, 2 * math.pi) - math.pi


FRAME_CACHE_MODES = ("auto", "true", "false")


def use_frame_cache(root: str | Path, mode: str | bool) -> bool:
    """``frame_cache`` option -> whether to read the cache: ``auto`` only when one exists already (building
    one decodes the whole dataset, train split included, which costs more than the test split alone)."""
    mode = str(mode).lower()
    if mode not in FRAME_CACHE_MODES:
        raise ConfigError(f"frame_cache={mode!r} is unknown; valid: {', '.join(FRAME_CACHE_MODES)}")
    from u0.training.frame_cache import CACHE_DIR, INDEX

    return mode == "true" or (mode == "auto" and (Path(root) / CACHE_DIR / INDEX).is_file())


def _has_cap(policy: Any) -> bool:
    sample = getattr(policy, "sample_actions", None)
    return (
        sample is not None
        and "return_target" in inspect.signature(sample).parameters
        and getattr(policy, "cap", None) is not None
    )


@torch.no_grad()
def cap_errors(
    policy: Any,
    root: str | Path,
    split: str = "test",
    batch_size: int = 32,
    frame_stride: int = 1,
    max_frames: int | None = None,
    seed: int = 0,
    num_workers: int = 0,
    video_backend: str = "pyav",
    frame_cache: bool = False,
) -> dict[str, dict[str, float]]:
    """CAP target error per category and overall, on the same frames as ``u0.ape.offline_ape``.

    ``cap_mse``: MSE of the normalised 6-d target; ``cap_pos_err_m``: |Δt| in metres;
    ``cap_rot_err_rad``: mean |wrapped Δ(roll, pitch, yaw)|.
    """
    from u0.training.data import open_dataset, read_episode_meta, read_split

    root = Path(root)
    ds = open_dataset(root, policy, split=None, episodes=read_split(root, split), video_backend=video_backend)
    if frame_cache:
        from u0.training.frame_cache import attach_frame_cache

        attach_frame_cache(ds)
    indices = list(range(0, len(ds), frame_stride))[: max_frames or None]
    loader = torch.utils.data.DataLoader(
        torch.utils.data.Subset(ds, indices),
        batch_size=batch_size,
        num_workers=num_workers,
        multiprocessing_context="forkserver" if num_workers > 0 else None,
    )
    categories = {i: r.get("category", "unknown") for i, r in read_episode_meta(root).items()}
    key = getattr(policy.config, "target_key", TARGET_KEY)
    generator = torch.Generator().manual_seed(seed)
    was_training = policy.training
    policy.eval()
    sums: dict[str, np.ndarray] = defaultdict(lambda: np.zeros(3))
    counts: dict[str, int] = defaultdict(int)
    try:
        for batch in loader:
            _actions, pred = policy.sample_actions(batch, generator=generator, return_target=True)
            pred, true = pred.float().cpu(), batch[key].float()
            mse = ((pred - policy.normalizer.normalize(key, true)) ** 2).mean(-1)
            phys = policy.normalizer.unnormalize(key, pred)
            pos = torch.linalg.norm(phys[:, :3] - true[:, :3], dim=-1)
            rot = _wrap(phys[:, 3:6] - true[:, 3:6]).abs().mean(-1)
            for ep, m, p, r in zip(batch["episode_index"].tolist(), mse.tolist(), pos.tolist(), rot.tolist()):
                for group in (categories.get(int(ep), "unknown"), "overall"):
                    sums[group] += (m, p, r)
                    counts[group] += 1
    finally:
        policy.train(was_training)
    names = ("cap_mse", "cap_pos_err_m", "cap_rot_err_rad")
    return {g: dict(zip(names, (sums[g] / counts[g]).tolist())) for g in counts}


def evaluate_offline(
    policy: Any,
    root: str | Path,
    split: str = "test",
    batch_size: int = 32,
    max_frames: int = 0,
    frame_stride: int = 1,
    num_workers: int = 0,
    seed: int = 0,
    cap: bool = True,
    video_backend: str = "pyav",
    frame_cache: str | bool = "auto",
) -> dict[str, Any]:
    """APE (``u0.ape.offline_ape``, the one implementation) plus the CAP error when the policy has CAP."""
    from u0.ape import offline_ape

    for need in ("sample_actions", "normalizer", "delta_timestamps", "dataset_features"):
        if not hasattr(policy, need):
            raise TypeError(
                f"offline APE needs a u0 BasePolicy (missing {need!r}); got {type(policy).__name__}"
            )
    t0 = time.perf_counter()
    common = dict(
        split=split,
        batch_size=batch_size,
        frame_stride=frame_stride,
        max_frames=max_frames or None,
        seed=seed,
        num_workers=num_workers,
        video_backend=video_backend,
        frame_cache=use_frame_cache(root, frame_cache),
    )
    ape = offline_ape(policy, root, **common)
    errors = cap_errors(policy, root, **common) if cap and _has_cap(policy) else None
    frames = ape["frames"]
    first = ape["first_action"]
    result: dict[str, Any] = {
        "split": split,
        "frames": int(sum(frames.values())),
        "frame_cache": common["frame_cache"],
        "horizon": int(ape["horizon"]),
        "has_cap": False,
        "by_category": {
            c: {
                "ape": ape["per_category"][c],
                "ape_first_action": first["per_category"][c],
                "frames": int(frames[c]),
            }
            for c in (*CATEGORIES, *sorted(set(frames) - set(CATEGORIES)))
            if c in frames
        },
        "overall": {
            "ape": ape["overall"],
            "ape_first_action": first["overall"],
            "frames": int(sum(frames.values())),
        },
    }
    if errors is not None:
        result["has_cap"] = True
        for group, values in errors.items():
            target = result["overall"] if group == "overall" else result["by_category"].setdefault(group, {})
            target.update(values)
    result["wall_s"] = time.perf_counter() - t0
    return result


def offline_table(runs: Sequence[tuple[str, Mapping[str, Any]]]) -> str:
    """The offline tables: first-action APE (every family on one horizon), then chunk APE over each
    policy's own horizon H (the paper's Table III), then the CAP error where a policy has CAP."""
    order = ("navigation", "grasping", "transport", "tracking")
    head = "| Model | Navigation | Grasping | Transport | Tracking | Overall |"
    rule = "|---|---|---|---|---|---|"

    def cell(m: Mapping[str, Any] | None, key: str, fmt: str = "{:.4f}") -> str:
        return fmt.format(m[key]) if m and m.get(key) is not None else "--"

    lines = ["First-action APE (the same horizon, one action, for every family):", "", head, rule]
    for name, r in runs:
        cells = [cell(r["by_category"].get(c), "ape_first_action") for c in order]
        lines.append(f"| {name} | " + " | ".join([*cells, cell(r["overall"], "ape_first_action")]) + " |")
    lines += ["", "Chunk APE over the policy's own horizon H (what the paper's Table III reports):", ""]
    lines += [head.replace("| Model |", "| Model (H) |"), rule]
    for name, r in runs:
        cells = [cell(r["by_category"].get(c), "ape") for c in order] + [cell(r["overall"], "ape")]
        lines.append(f"| {name} ({r.get('horizon', '?')}) | " + " | ".join(cells) + " |")
    cap_runs = [(n, r) for n, r in runs if r.get("has_cap")]
    if cap_runs:
        lines += ["", "CAP target error (normalised MSE / position m / angle rad):", "", head, rule]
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
        if cfg.policy.startswith("lerobot:"):  # a lerobot-train folder, through lerobot's own processors
            from .lerobot_policy import LeRobotOfflineAdapter, load_lerobot_policy

            policy = LeRobotOfflineAdapter(load_lerobot_policy(cfg.policy, device=cfg.device))
        elif not Path(cfg.policy).is_dir():
            raise ConfigError(
                f"policy={cfg.policy!r} must be a checkpoint folder or lerobot:<pretrained_model folder>"
            )
        else:
            policy = _load_checkpoint(cfg.policy, cfg.device)
        result = evaluate_offline(
            policy,
            cfg.data["root"],
            cfg.split,
            batch_size=cfg.batch_size,
            max_frames=cfg.max_frames,
            frame_stride=cfg.frame_stride,
            num_workers=cfg.num_workers,
            cap=cfg.cap,
            frame_cache=cfg.frame_cache,
        )
    except (ConfigError, KeyError, FileNotFoundError) as err:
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
