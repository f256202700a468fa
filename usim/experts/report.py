"""Expert success report: run the experts with noise on N seeds per task, tabulate SR, duration, path, frames.

Episodes run in parallel worker processes; each finished episode is appended to ``episodes.jsonl`` in the
output folder at once, so an interrupted report resumes where it stopped. The table goes to ``report.md``
and ``report.json`` (written to a temporary name, then renamed).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

CATEGORIES = ("grasping", "navigation", "transport", "tracking")


@dataclass
class EpisodeResult:
    task: str
    index: int
    seed: int
    category: str
    success: bool
    duration_s: float
    path_length_m: float
    frames: int
    perturbations: int
    perturbed_frames: int
    failure: str | None
    wall_s: float


def run_episode(
    task_id: str, index: int, seed_base: int = 0, noise: bool = True, render: bool = False
) -> EpisodeResult:
    """One expert episode on ``collection_seed(task_id, index, seed_base)``; no cameras unless ``render``."""
    import usim
    from usim.experts import make_expert
    from usim.seeds import collection_seed

    seed = collection_seed(task_id, index, seed_base)
    t0 = time.time()
    env = usim.make(task_id, cameras=render, render_mode=None)
    try:
        obs, info = env.reset(seed=seed)
        expert = make_expert(env, noise=noise, seed=seed)
        expert.reset(obs, info)
        frames = perturbed = 0
        terminated = truncated = False
        while not (terminated or truncated):
            label, executed = expert.act(obs, info)
            perturbed += int(expert.perturbation_active)
            obs, _, terminated, truncated, info = env.step(executed)
            frames += 1
        return EpisodeResult(
            task=task_id,
            index=index,
            seed=seed,
            category=str(info.get("category", "")),
            success=bool(info.get("success", False)),
            duration_s=float(info.get("time_s", frames * 0.1)),
            path_length_m=float(info.get("path_length", float("nan"))),
            frames=frames,
            perturbations=int(expert.injector.count),
            perturbed_frames=perturbed,
            failure=info.get("failure"),
            wall_s=time.time() - t0,
        )
    finally:
        env.close()


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def load_results(path: Path) -> list[EpisodeResult]:
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        if line.strip():
            try:
                out.append(EpisodeResult(**json.loads(line)))
            except (json.JSONDecodeError, TypeError):
                continue  # a line cut by an interruption: that episode simply reruns
    return out


def summarise(results: list[EpisodeResult], tasks: list[str]) -> list[dict]:
    """One row per task (then per category, then overall): SR with Wilson CI and means over successes."""
    by_task = defaultdict(list)
    for r in results:
        by_task[r.task].append(r)
    rows = []

    def row(name: str, category: str, rs: list[EpisodeResult]) -> dict:
        ok = [r for r in rs if r.success]
        lo, hi = wilson_interval(len(ok), len(rs))
        dur = [r.duration_s for r in ok]
        return {
            "task": name,
            "category": category,
            "episodes": len(rs),
            "successes": len(ok),
            "sr": len(ok) / len(rs) if rs else float("nan"),
            "sr_ci95": [lo, hi],
            "duration_mean_s": float(np.mean(dur)) if dur else float("nan"),
            "duration_std_s": float(np.std(dur)) if dur else float("nan"),
            "path_mean_m": float(np.nanmean([r.path_length_m for r in ok])) if ok else float("nan"),
            "frames": int(sum(r.frames for r in rs)),
            "perturbed_share": float(sum(r.perturbed_frames for r in rs) / max(1, sum(r.frames for r in rs))),
            "failures": sorted({str(r.failure) for r in rs if not r.success}),
        }

    for t in tasks:
        if by_task.get(t):
            rows.append(row(t, by_task[t][0].category, by_task[t]))
    for c in CATEGORIES:
        rs = [r for r in results if r.category == c and r.task in tasks]
        if rs:
            rows.append(row(f"[{c}]", c, rs))
    rs = [r for r in results if r.task in tasks]
    if rs:
        rows.append(row("[all]", "all", rs))
    return rows


def format_table(rows: list[dict]) -> str:
    cols = ["task", "category", "SR", "95% CI", "mean duration (s)", "mean path (m)", "frames", "perturbed"]
    head = "| " + " | ".join([*cols, "failures"]) + " |"
    lines = [head, "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lo, hi = r["sr_ci95"]
        lines.append(
            f"| {r['task']} | {r['category']} | {r['successes']}/{r['episodes']} ({100 * r['sr']:.0f}%) "
            f"| {100 * lo:.0f}–{100 * hi:.0f}% | {r['duration_mean_s']:.1f} ± {r['duration_std_s']:.1f} "
            f"| {r['path_mean_m']:.1f} | {r['frames']} | {100 * r['perturbed_share']:.0f}% "
            f"| {', '.join(f for f in r['failures'] if f != 'None') or '-'} |"
        )
    return "\n".join(lines)


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def run_report(
    tasks: list[str],
    seeds: int,
    out: Path,
    workers: int = 2,
    seed_base: int = 0,
    noise: bool = True,
    render: bool = False,
    command: str = "",
) -> list[dict]:
    out.mkdir(parents=True, exist_ok=True)
    log = out / "episodes.jsonl"
    done = {(r.task, r.index) for r in load_results(log)}
    todo = [(t, i) for t in tasks for i in range(seeds) if (t, i) not in done]
    if todo:
        print(f"running {len(todo)} episodes ({len(done)} already in {log}) on {workers} workers", flush=True)
    if log.exists() and log.stat().st_size and not log.read_bytes().endswith(b"\n"):
        with log.open("a") as f:
            f.write("\n")  # a line cut by an interruption stays alone (and ignored)
    with log.open("a") as f:
        if workers <= 1:
            for t, i in todo:
                _record(f, run_episode(t, i, seed_base, noise, render))
        else:
            with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
                futs = [pool.submit(run_episode, t, i, seed_base, noise, render) for t, i in todo]
                for fut in as_completed(futs):
                    _record(f, fut.result())
    results = [r for r in load_results(log) if r.index < seeds]
    rows = summarise(results, tasks)
    table = format_table(rows)
    md = f"# Expert report\n\nCommand: `{command}`\n\nnoise={noise}, seeds per task={seeds}\n\n{table}\n"
    _atomic_write(out / "report.md", md)
    _atomic_write(out / "report.json", json.dumps(rows, indent=1))
    print(table, flush=True)
    return rows


def _record(f, r: EpisodeResult) -> None:
    f.write(json.dumps(asdict(r)) + "\n")
    f.flush()
    status = "ok " if r.success else "FAIL"
    print(
        f"{status} {r.task} #{r.index} t={r.duration_s:.1f}s path={r.path_length_m:.1f}m "
        f"pert={r.perturbations} wall={r.wall_s:.0f}s {r.failure or ''}",
        flush=True,
    )
