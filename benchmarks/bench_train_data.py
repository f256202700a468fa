"""Training samples/s on the real data path: video decoding vs the decoded-frame cache vs compute only.

    .venv/bin/python benchmarks/bench_train_data.py --data outputs/study/data-<hash> [--recipe u0_tiny]
        [--steps 30] [--threads 1] [--workers 0] [--png docs/study/speed.png]
        [--override policy.backbone.tokenizer=byte ...]   # recipe overrides, e.g. the tokenizer before
    .venv/bin/python benchmarks/bench_train_data.py --compute-only --threads 2 --batch-size 16 32 64

Each mode runs the same training steps (batch 16, AdamW) of the recipe's policy on the dataset's train
split through a DataLoader, as train.py does: ``decode`` (lerobot's pyav decoding per sample),
``frame_cache`` (u0/training/frame_cache.py), ``compute`` (one batch repeated: the model's ceiling).
It also times ``data only`` (the loader alone) for both. Prints a Markdown table with the machine load.
``--compute-only`` times the model alone at each ``--batch-size`` given, in interleaved rounds (median
step time), which is what picks the batch that fits the most samples into a fixed training time.
Without ``--data`` a synthetic 64-px dataset is written to a temporary folder.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("WANDB_MODE", "offline")

import torch  # noqa: E402


def _loader(ds, batch: int, workers: int):
    return torch.utils.data.DataLoader(
        ds,
        batch_size=batch,
        shuffle=True,
        drop_last=True,
        num_workers=workers,
        multiprocessing_context="forkserver" if workers else None,
        generator=torch.Generator().manual_seed(0),
    )


def _rate(loader, steps: int, step_fn, warmup: int = 3) -> float:
    it = iter(loader)
    for _ in range(warmup):
        step_fn(next(it))
    n, t0 = 0, time.perf_counter()
    for _ in range(steps):
        batch = next(it)
        step_fn(batch)
        n += batch["action"].shape[0]
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="")
    ap.add_argument("--recipe", default="u0_tiny")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--batch-size", type=int, nargs="+", default=[16])
    ap.add_argument("--compute-only", action="store_true", help="only the model's ceiling, per batch size")
    ap.add_argument("--rounds", type=int, default=2, help="--compute-only: interleaved rounds per batch size")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--png", default="")
    ap.add_argument("--override", action="append", default=[], help="recipe key=value (repeatable)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    from u0.testing import compose_recipe, write_synthetic_dataset
    from u0.training.data import dataset_stats, open_dataset
    from u0.training.frame_cache import attach_frame_cache, build_frame_cache
    from u0.training.loop import build_policy

    tmp = tempfile.TemporaryDirectory()
    root = Path(args.data) if args.data else write_synthetic_dataset(Path(tmp.name) / "u", 6, 60, 64)
    cfg = compose_recipe(args.recipe, [f"data.root={root}", *args.override])
    from omegaconf import OmegaConf

    torch.manual_seed(0)
    policy = build_policy(OmegaConf.to_container(cfg.policy, resolve=True), dataset_stats(root))
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-4)

    def train_step(batch) -> None:
        loss, _ = policy(batch)
        loss.backward()
        opt.step()
        opt.zero_grad(set_to_none=True)

    def data_only(batch) -> None:
        pass

    if args.compute_only:
        _compute_table(args, policy, train_step, open_dataset(root, policy, split="train"))
        tmp.cleanup()
        return
    args.batch_size = args.batch_size[0]
    decode = open_dataset(root, policy, split="train")
    t0 = time.perf_counter()
    build_frame_cache(decode.meta, root)
    build_s = time.perf_counter() - t0
    cached = attach_frame_cache(open_dataset(root, policy, split="train"))
    load0 = os.getloadavg()[0]
    rows = []
    for name, ds in (("decode", decode), ("frame_cache", cached)):
        rows.append(
            (f"{name}: data only", _rate(_loader(ds, args.batch_size, args.workers), args.steps, data_only))
        )
        rows.append(
            (f"{name}: train step", _rate(_loader(ds, args.batch_size, args.workers), args.steps, train_step))
        )
    fixed = next(iter(_loader(cached, args.batch_size, 0)))
    rows.append(
        ("compute only (one batch repeated)", _rate([fixed] * (args.steps + 3), args.steps, train_step))
    )
    load1 = os.getloadavg()[0]
    frames, size = len(decode), decode.meta.features[decode.meta.video_keys[0]]["shape"][:2]
    print(
        f"\n{args.recipe} {' '.join(args.override)}, batch {args.batch_size}, {args.threads} thread(s), "
        f"{args.workers} loader workers, "
        f"{frames} train frames at {size[0]}x{size[1]}, 2 cameras; load {load0:.1f} -> {load1:.1f}; "
        f"cache build {build_s:.0f} s (0 when it existed)\n"
    )
    print("| path | samples/s |\n|---|---|")
    for name, rate in rows:
        print(f"| {name} | {rate:.1f} |")
    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 3))
        names = [r[0] for r in rows]
        ax.barh(names, [r[1] for r in rows], color=["C0", "C0", "C1", "C1", "C2"])
        ax.set_xlabel("samples/s")
        ax.set_title(f"{args.recipe} training throughput (load {load0:.0f}-{load1:.0f})", fontsize=9)
        ax.invert_yaxis()
        fig.tight_layout()
        fig.savefig(args.png, dpi=120)
        print(f"\nchart: {args.png}")
    tmp.cleanup()


def _compute_table(args, policy, train_step, ds) -> None:
    """Median step time per batch size, sizes interleaved round by round so load drifts hit all alike."""
    import statistics

    batches = {
        b: next(iter(torch.utils.data.DataLoader(ds, batch_size=b, shuffle=True))) for b in args.batch_size
    }
    for b in batches.values():  # warm-up: allocator, kernels
        train_step(b)
    times: dict[int, list[float]] = {b: [] for b in batches}
    load0 = os.getloadavg()[0]
    for _ in range(args.rounds):
        for b, batch in batches.items():
            for _ in range(args.steps):
                t0 = time.perf_counter()
                train_step(batch)
                times[b].append(time.perf_counter() - t0)
    load1 = os.getloadavg()[0]
    print(
        f"\n{args.recipe} {' '.join(args.override)}, compute only (one batch repeated), {args.threads} "
        f"thread(s), {args.rounds} x {args.steps} steps per batch size; load {load0:.1f} -> {load1:.1f}\n"
    )
    base = args.batch_size[0]
    rate = {b: b / statistics.median(t) for b, t in times.items()}
    print(f"| batch | median ms/step | samples/s | vs batch {base} |\n|---|---|---|---|")
    for b, t in times.items():
        print(f"| {b} | {1e3 * statistics.median(t):.1f} | {rate[b]:.1f} | {rate[b] / rate[base]:.2f}x |")


if __name__ == "__main__":
    main()
