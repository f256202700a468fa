"""The training loop: any registered ``policy`` kind, one recipe, accelerate for devices/precision/DDP.

``train(cfg)`` is what ``train.py`` calls. Reproducibility: the data order depends on (seed, epoch) only,
and the global RNG is reseeded from (seed, step, rank) before every step, so a run resumed from a
checkpoint replays exactly the batches, noise and dropout of the uninterrupted one.
"""

from __future__ import annotations

import copy
import json
import math
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from u0 import registry
from u0.training.checkpoint import last_checkpoint, load_checkpoint, save_checkpoint, trim_metrics
from u0.training.data import (
    BalancedEpochSampler,
    CachedDataset,
    EpochShuffleSampler,
    balance_weights,
    frame_groups,
    open_dataset,
)


class NonFiniteLossError(FloatingPointError):
    """Raised when the loss becomes NaN/inf; the message names the step and the last good checkpoint."""


def resolve_mixed_precision(value: str) -> str:
    if value != "auto":
        return value
    if torch.cuda.is_available():
        return "bf16" if torch.cuda.is_bf16_supported() else "fp16"
    return "no"


def make_sampler(cfg, dataset, main: bool = True) -> EpochShuffleSampler:
    """Uniform over frames, or (``data.balance_by=<episode field>``) balanced over groups of episodes:
    with the paper's shares a navigation task holds 3.9 % of the frames, 5 % when every task is sampled
    equally (docs/study/levers.md)."""
    key = cfg.data.get("balance_by")
    if not key:
        return EpochShuffleSampler(len(dataset), seed=cfg.seed)
    base = getattr(dataset, "dataset", dataset)  # CachedDataset wraps the LeRobotDataset
    groups = frame_groups(base, cfg.data.root, str(key))
    group_weights = cfg.data.get("group_weights") or {}
    if isinstance(group_weights, DictConfig):
        group_weights = OmegaConf.to_container(group_weights)
    weights = balance_weights(groups, float(cfg.data.get("balance_power", 1.0)), group_weights)
    if main:
        _, inverse = np.unique(np.asarray(groups, dtype=str), return_inverse=True)
        mass = np.bincount(inverse, weights=weights)
        print(
            f"sampling balanced by {key}: {len(mass)} groups, "
            f"{mass.min():.3f}-{mass.max():.3f} of the draws each"
        )
    return BalancedEpochSampler(weights, seed=cfg.seed)


def build_policy(policy_cfg: dict[str, Any], stats: dict):
    """``policy_cfg = {"kind": <registered policy>, **its config}`` -> a fresh policy fitted to ``stats``."""
    cfg = dict(policy_cfg)
    kind = cfg.pop("kind", None)
    if kind is None:
        raise KeyError(f"policy.kind is required; registered policies: {registry.available('policy')}")
    return registry.get("policy", kind).from_dataset_stats(cfg, stats)


def cosine_with_warmup(optimizer, total_steps: int, warmup_steps: int, min_ratio: float = 0.0):
    def factor(step: int) -> float:
        if step < warmup_steps:
            return (step + 1) / max(1, warmup_steps)
        progress = (step - warmup_steps) / max(1, total_steps - warmup_steps)
        return min_ratio + (1 - min_ratio) * 0.5 * (1 + math.cos(math.pi * min(1.0, progress)))

    return torch.optim.lr_scheduler.LambdaLR(optimizer, factor)


@torch.no_grad()
def vision_parameters(policy: torch.nn.Module) -> list[torch.nn.Parameter]:
    """The trainable parameters of the policy's vision towers (``vision_modules()`` of its VLM, found as
    ``policy.backbone`` or ``policy.vlm``)."""
    vlm = getattr(policy, "backbone", None)
    if vlm is None:
        vlm = getattr(policy, "vlm", None)
    modules = vlm.vision_modules() if vlm is not None and hasattr(vlm, "vision_modules") else []
    return [p for m in modules for p in m.parameters() if p.requires_grad]


def param_groups(policy: torch.nn.Module, lr: float, vision_lr_scale: float = 1.0) -> list[dict]:
    """AdamW groups: one (the default), or the vision towers at ``lr * vision_lr_scale`` and the rest at
    ``lr``. Why: from random init the vision tower of a tiny VLA gets ~30x less gradient than the action
    expert (docs/study/levers.md) and its features stay uninformative."""
    params = [p for p in policy.parameters() if p.requires_grad]
    if vision_lr_scale == 1.0:
        return [{"params": params}]  # the optimiser state layout of runs before this option
    if not vision_lr_scale > 0:
        raise ValueError(f"train.vision_lr_scale must be > 0, got {vision_lr_scale}")
    vision = vision_parameters(policy)
    if not vision:
        raise ValueError("train.vision_lr_scale is set but the policy has no trainable vision tower")
    ids = {id(p) for p in vision}
    rest = [p for p in params if id(p) not in ids]
    return [{"params": rest}, {"params": vision, "lr": lr * vision_lr_scale}]


def ema_update(ema_model: torch.nn.Module, model: torch.nn.Module, decay: float) -> None:
    ema_params = [p for p in ema_model.parameters()]
    params = [p.detach() for p in model.parameters()]
    torch._foreach_lerp_(ema_params, params, 1.0 - decay)
    for eb, b in zip(ema_model.buffers(), model.buffers()):
        eb.copy_(b)


def _default_output_dir(cfg: DictConfig) -> Path:
    return Path("outputs/train") / f"{cfg.name}-{datetime.now():%Y%m%d-%H%M%S}"


class _Logger:
    """metrics.jsonl always; wandb (offline by default) unless ``logger=none``."""

    def __init__(self, cfg: DictConfig, run_dir: Path, enabled: bool):
        self.enabled = enabled
        self.file = open(run_dir / "metrics.jsonl", "a") if enabled else None
        self.wandb = None
        if enabled and cfg.logger == "wandb":
            import wandb

            id_file = run_dir / "wandb_id.txt"
            run_id = id_file.read_text().strip() if id_file.is_file() else wandb.util.generate_id()
            id_file.write_text(run_id)
            self.wandb = wandb.init(
                project=cfg.wandb.project,
                entity=cfg.wandb.entity,
                mode=cfg.wandb.mode,
                dir=str(run_dir),
                id=run_id,
                resume="allow",
                name=run_dir.name,
                config=OmegaConf.to_container(cfg, resolve=True),
            )
        elif enabled and cfg.logger not in ("none", None):
            raise KeyError(f"unknown logger {cfg.logger!r}; valid: wandb, none")

    def log(self, step: int, values: dict) -> None:
        if not self.enabled:
            return
        self.file.write(json.dumps({"step": step, **values}) + "\n")
        self.file.flush()
        if self.wandb is not None:
            self.wandb.log(values, step=step)

    def close(self) -> None:
        if self.file:
            self.file.close()
        if self.wandb is not None:
            self.wandb.finish()


def train(cfg: DictConfig) -> Path:
    """Train the recipe's policy; returns the run folder (``pretrained_model/``, ``ape.md`` ...)."""
    from accelerate import Accelerator
    from accelerate.utils import broadcast_object_list
    from tqdm import tqdm

    tcfg = cfg.train
    if tcfg.get("cpu_threads"):
        torch.set_num_threads(int(tcfg.cpu_threads))
    accelerator = Accelerator(
        mixed_precision=resolve_mixed_precision(tcfg.mixed_precision),
        gradient_accumulation_steps=tcfg.gradient_accumulation_steps,
        cpu=not torch.cuda.is_available(),
    )
    main = accelerator.is_main_process
    from u0.training import fsdp as sharded

    fsdp = sharded.is_fsdp(accelerator)  # chosen by the accelerate config (docs/multi_gpu.md)
    if fsdp and tcfg.ema:
        raise ValueError(
            "train.ema is not supported under FSDP (the EMA copy would be a full model per rank)"
        )
    if cfg.resume and not cfg.output_dir:
        raise ValueError("resume=true needs output_dir=<the run folder to continue>")
    holder = [str(cfg.output_dir) if cfg.output_dir else str(_default_output_dir(cfg))]
    broadcast_object_list(holder)  # one folder for all processes, even if their clocks differ
    run_dir = Path(holder[0])
    resume_from = last_checkpoint(run_dir) if cfg.resume else None
    if cfg.resume and resume_from is None:
        raise FileNotFoundError(f"resume=true but {run_dir}/checkpoints has no complete checkpoint")
    if main:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
        # the steps after the checkpoint are redone (a fresh start redoes all): log each step once
        trim_metrics(run_dir, int(resume_from.name.split("_")[1]) if resume_from is not None else None)
    recipe = OmegaConf.to_container(cfg, resolve=True)

    # --- data and policy --------------------------------------------------------------------------
    from u0.training.data import split_stats

    stats = split_stats(cfg.data.root, cfg.data.train_split)  # the train split only: no test-set leakage
    torch.manual_seed(cfg.seed)  # the initial weights depend on the seed only
    policy = build_policy(OmegaConf.to_container(cfg.policy, resolve=True), stats)
    dataset = open_dataset(
        cfg.data.root,
        policy,
        split=cfg.data.train_split,
        video_backend=cfg.data.video_backend,
        repo_id=cfg.data.repo_id,
    )
    if cfg.data.get("frame_cache"):
        from u0.training.frame_cache import attach_frame_cache, build_frame_cache

        if main:  # one process decodes; the others wait and map the finished arrays
            build_frame_cache(dataset.meta, dataset.root)
        accelerator.wait_for_everyone()
        attach_frame_cache(dataset)
    if cfg.data.cache_items:
        dataset = CachedDataset(dataset)
    per_device = tcfg.batch_size // (accelerator.num_processes * tcfg.gradient_accumulation_steps)
    if per_device < 1:
        raise ValueError(f"train.batch_size={tcfg.batch_size} is smaller than the number of processes")
    sampler = make_sampler(cfg, dataset, main)
    workers = int(cfg.data.num_workers)
    loader = torch.utils.data.DataLoader(
        dataset,
        batch_size=per_device,
        sampler=sampler,
        num_workers=workers,
        drop_last=len(dataset) >= per_device,
        multiprocessing_context=cfg.data.worker_start_method if workers > 0 else None,
        persistent_workers=workers > 0,
        pin_memory=torch.cuda.is_available(),
    )
    ema_decay = tcfg.ema
    ema_policy = copy.deepcopy(policy).requires_grad_(False) if ema_decay else None

    optimizer = torch.optim.AdamW(
        param_groups(policy, tcfg.lr, float(tcfg.get("vision_lr_scale", 1.0))),
        lr=tcfg.lr,
        betas=tuple(tcfg.betas),
        eps=tcfg.eps,
        weight_decay=tcfg.weight_decay,
    )
    scheduler = cosine_with_warmup(
        optimizer, tcfg.steps, int(tcfg.warmup_ratio * tcfg.steps), tcfg.min_lr_ratio
    )
    start_step = 0
    if resume_from is not None and not fsdp:
        start_step = int(load_checkpoint(resume_from, policy, optimizer, scheduler, ema_policy)["step"])
    policy, optimizer, loader = accelerator.prepare(policy, optimizer, loader)
    if resume_from is not None and fsdp:  # shards go into the prepared (sharded) model and optimiser
        start_step = int(sharded.load_sharded_checkpoint(accelerator, resume_from, scheduler)["step"])
    if ema_policy is not None:
        ema_policy.to(accelerator.device)
    raw_policy = accelerator.unwrap_model(policy)
    params = [p for p in policy.parameters() if p.requires_grad]  # FSDP replaces them with shards

    batches_per_epoch = len(loader)
    if batches_per_epoch == 0:
        raise ValueError(f"the train split has {len(dataset)} frames: fewer than one batch")
    logger = _Logger(cfg, run_dir, main)
    bar = tqdm(
        total=tcfg.steps, initial=start_step, disable=not main or not tcfg.progress, dynamic_ncols=True
    )
    last_good = resume_from
    stop_at = tcfg.stop_at_step if tcfg.stop_at_step is not None else tcfg.steps

    last_saved_step = start_step if resume_from is not None else None  # the same on every rank

    def checkpoint(step: int) -> None:
        nonlocal last_good, last_saved_step
        last_saved_step = step
        accelerator.wait_for_everyone()
        if fsdp:
            last_good = sharded.save_sharded_checkpoint(accelerator, run_dir, step, scheduler, tcfg.keep_last)
        elif main:
            last_good = save_checkpoint(
                run_dir, step, raw_policy, optimizer, scheduler, recipe, ema_policy, keep_last=tcfg.keep_last
            )
        accelerator.wait_for_everyone()

    from u0.training.augment import make_augment

    augment = make_augment(tcfg.get("augment"))  # training only: evaluation never sees it
    step = start_step
    tic, seen = time.perf_counter(), 0
    policy.train()
    try:
        while step < min(tcfg.steps, stop_at):
            epoch, skip = divmod(step, batches_per_epoch)
            epoch_loader = accelerator.skip_first_batches(loader, skip) if skip else loader
            # accelerate's loaders re-set the sampler's epoch from their own pass counter on iteration;
            # align that counter first, so a resumed (or skipped) pass draws this epoch's permutation.
            if hasattr(epoch_loader, "set_epoch"):
                epoch_loader.set_epoch(epoch)
            sampler.set_epoch(epoch)
            for batch in epoch_loader:
                torch.manual_seed(cfg.seed * 1_000_003 + step * 1024 + accelerator.process_index)
                if augment is not None:
                    batch = augment(batch)
                with accelerator.accumulate(policy):
                    loss, logs = policy(batch)
                    bad = accelerator.reduce(
                        (~torch.isfinite(loss.detach())).float().reshape(1), reduction="sum"
                    )
                    if float(bad) > 0:
                        where = last_good if last_good is not None else "none (no checkpoint saved yet)"
                        if main:
                            (run_dir / "FAILED.json").write_text(
                                json.dumps(
                                    {
                                        "step": step + 1,
                                        "loss": float(loss.detach()),
                                        "last_checkpoint": str(where),
                                    }
                                )
                            )
                        raise NonFiniteLossError(
                            f"non-finite loss ({float(loss.detach())}) at step {step + 1}; training stopped, "
                            f"last good checkpoint: {where}"
                        )
                    accelerator.backward(loss)
                    grad_norm = None
                    if accelerator.sync_gradients and tcfg.grad_clip:
                        grad_norm = accelerator.clip_grad_norm_(params, tcfg.grad_clip)
                    optimizer.step()
                    if accelerator.sync_gradients:  # one schedule step per optimiser step, not micro-batch
                        scheduler.step()
                    optimizer.zero_grad(set_to_none=True)
                if not accelerator.sync_gradients:
                    continue
                step += 1
                if ema_policy is not None:
                    ema_update(ema_policy, raw_policy, ema_decay)
                seen += per_device * accelerator.num_processes * tcfg.gradient_accumulation_steps
                if step % tcfg.log_every == 0 or step == tcfg.steps:
                    rate = seen / max(time.perf_counter() - tic, 1e-9)
                    values = {**logs, "lr": scheduler.get_last_lr()[0], "samples_per_s": rate, "epoch": epoch}
                    if grad_norm is not None:
                        values["grad_norm"] = float(grad_norm)
                    logger.log(step, values)
                    bar.set_postfix(loss=f"{logs['loss']:.4f}", sps=f"{rate:.1f}")
                bar.update(1)
                if tcfg.save_every and step % tcfg.save_every == 0:
                    checkpoint(step)
                if step >= min(tcfg.steps, stop_at):
                    break
        if step >= tcfg.steps:
            if last_saved_step != step:
                checkpoint(step)
            final = ema_policy if ema_policy is not None else raw_policy
            if fsdp:  # gather the shards; evaluate the gathered copy
                sharded.save_final_policy(
                    accelerator, policy, raw_policy, run_dir / "pretrained_model", recipe
                )
                if main and cfg.eval.enabled:
                    from u0 import load_policy

                    final = load_policy(run_dir / "pretrained_model", device=accelerator.device)
            elif main:
                final.save_pretrained(run_dir / "pretrained_model", recipe=recipe)
            if main and cfg.eval.enabled:
                _final_eval(cfg, final, run_dir)
        elif step >= stop_at and last_saved_step != step:
            checkpoint(step)
    finally:
        bar.close()
        logger.close()
    accelerator.wait_for_everyone()
    return run_dir


def _final_eval(cfg: DictConfig, policy, run_dir: Path) -> None:
    from u0.ape import offline_ape, write_ape
    from u0.training.data import read_split

    if not read_split(cfg.data.root, cfg.data.test_split):
        message = f"offline APE skipped: split {cfg.data.test_split!r} of {cfg.data.root} has no episodes"
        print(message)
        (run_dir / "ape.md").write_text(message + "\n")
        return
    result = offline_ape(
        policy,
        cfg.data.root,
        split=cfg.data.test_split,
        batch_size=cfg.eval.batch_size,
        frame_stride=cfg.eval.frame_stride,
        max_frames=cfg.eval.max_frames,
        seed=cfg.eval.seed,
        video_backend=cfg.data.video_backend,
    )
    write_ape(result, run_dir, model=cfg.name)
