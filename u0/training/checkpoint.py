"""Training checkpoints: ``checkpoints/step_XXXXXX/`` holds the policy (``pretrained_model/``, loadable by
``u0.load_policy``) and the training state (optimizer moments, scheduler, step, raw weights when EMA is
on) in safetensors + json -- no pickle. ``checkpoints/last`` names the newest complete one; each folder
is written under a temporary name and renamed, so an interrupted save never corrupts the last good one.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from u0.policy_base import atomic_write_dir

POLICY_DIR = "pretrained_model"
STATE_TENSORS = "training_state.safetensors"
STATE_JSON = "training_state.json"
LAST = "last"


def _optimizer_to_flat(optimizer: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict]:
    sd = optimizer.state_dict()
    tensors = {}
    scalars: dict[str, dict] = {}
    for pid, state in sd["state"].items():
        for name, value in state.items():
            if isinstance(value, torch.Tensor):
                tensors[f"optim.{pid}.{name}"] = value.detach().cpu().contiguous()
            else:
                scalars.setdefault(str(pid), {})[name] = value
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def _optimizer_from_flat(optimizer, tensors: dict[str, torch.Tensor], info: dict) -> None:
    state: dict[int, dict] = {}
    for key, value in tensors.items():
        if key.startswith("optim."):
            _, pid, name = key.split(".", 2)
            state.setdefault(int(pid), {})[name] = value
    for pid, values in info.get("scalars", {}).items():
        state.setdefault(int(pid), {}).update(values)
    optimizer.load_state_dict({"state": state, "param_groups": info["param_groups"]})


def save_checkpoint(
    run_dir: Path,
    step: int,
    policy,
    optimizer,
    scheduler,
    recipe: dict,
    ema_policy=None,
    extra: dict | None = None,
    keep_last: int = 2,
) -> Path:
    """Write ``checkpoints/step_<step>`` atomically, point ``last`` at it, prune older ones."""
    ckpt_root = Path(run_dir) / "checkpoints"
    name = f"step_{step:06d}"

    def write(tmp: Path) -> None:
        (ema_policy if ema_policy is not None else policy).save_pretrained(tmp / POLICY_DIR, recipe=recipe)
        tensors, info = _optimizer_to_flat(optimizer)
        if ema_policy is not None:  # the policy folder holds the EMA weights; keep the raw ones for resume
            tensors.update(
                {f"model.{k}": v.detach().cpu().contiguous() for k, v in policy.state_dict().items()}
            )
        tensors["rng.torch"] = torch.get_rng_state()
        save_file(tensors, str(tmp / STATE_TENSORS))
        meta = {"step": step, "optimizer": info, "scheduler": scheduler.state_dict(), **(extra or {})}
        (tmp / STATE_JSON).write_text(json.dumps(meta, default=float))

    path = atomic_write_dir(ckpt_root / name, write)
    tmp_last = ckpt_root / f".{LAST}.tmp"
    tmp_last.write_text(name)
    os.replace(tmp_last, ckpt_root / LAST)
    done = sorted(p for p in ckpt_root.glob("step_*") if p.is_dir())
    for old in done[:-keep_last] if keep_last > 0 else []:
        shutil.rmtree(old, ignore_errors=True)
    return path


def last_checkpoint(run_dir: Path) -> Path | None:
    marker = Path(run_dir) / "checkpoints" / LAST
    if not marker.is_file():
        return None
    path = marker.parent / marker.read_text().strip()
    return path if path.is_dir() else None


def load_checkpoint(path: Path, policy, optimizer, scheduler, ema_policy=None) -> dict:
    """Restore weights, optimizer and scheduler in place; returns the saved json (with ``step``)."""
    from safetensors.torch import load_model

    path = Path(path)
    meta = json.loads((path / STATE_JSON).read_text())
    tensors = load_file(str(path / STATE_TENSORS))
    if ema_policy is not None:
        load_model(ema_policy, str(path / POLICY_DIR / "model.safetensors"), strict=True)
        raw = {k[len("model.") :]: v for k, v in tensors.items() if k.startswith("model.")}
        policy.load_state_dict(raw, strict=True)
    else:
        load_model(policy, str(path / POLICY_DIR / "model.safetensors"), strict=True)
    _optimizer_from_flat(optimizer, tensors, meta["optimizer"])
    scheduler.load_state_dict(meta["scheduler"])
    if "rng.torch" in tensors:
        torch.set_rng_state(tensors["rng.torch"])
    return meta
