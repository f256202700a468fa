"""``collect(cfg)``: plan the jobs, guard the output folder, run the workers, merge, summarise."""

from __future__ import annotations

import fcntl
import json
import multiprocessing as mp
import os
import queue
import resource
import shutil
import sys
import time
import uuid
from dataclasses import asdict, dataclass
from pathlib import Path

from tqdm import tqdm

from usim.collect.card import dropped_table, table_ii
from usim.collect.config import CollectConfig, ConfigError, episode_plan
from usim.collect.jobs import (
    WORK_DIR,
    EpisodeRecord,
    all_jobs,
    discard_uncommitted,
    finished_jobs,
    load_records,
    next_attempt,
    shard_dir,
    shard_jobs,
    write_json_atomic,
)
from usim.collect.merge import MERGED_MARKER, merge
from usim.collect.source import make_source
from usim.collect.worker import WriteError, quiet_codec_logs, spawned_worker, worker_loop

COLLECT_META = "collect.json"
_MUST_MATCH = ("source", "image_size")  # even resume=true cannot mix these


@dataclass
class CollectResult:
    out: Path
    planned: int  # episodes in the whole plan (all shards)
    done: int  # jobs finished (all shards)
    merged: bool
    records: list[EpisodeRecord]  # every committed attempt (all shards)
    kept: list[EpisodeRecord]  # merged dataset, in episode_index order (empty until merged)
    frames_per_s: float  # this run's collection rate (from the first frame on)
    frames_this_run: int = 0
    cpu_s_this_run: float = 0.0  # CPU seconds of the workers (spawned: their start-up included)


def _fingerprint(cfg: CollectConfig, plan: dict[str, int]) -> dict:
    return {
        "source": cfg.source,
        "image_size": cfg.image_size,
        "seed_base": cfg.seed_base,
        "max_duration_s": cfg.max_duration_s,
        "noise": cfg.noise,
        "keep_failures": cfg.keep_failures,
        "max_attempts": cfg.max_attempts,
        "plan": plan,
    }


def _prepare_out(out: Path, cfg: CollectConfig, fingerprint: dict) -> None:
    """Refuse to write over something else; decide between a fresh start and a resume."""
    work = out / WORK_DIR
    meta_path = work / COLLECT_META
    if cfg.overwrite and out.exists():
        shutil.rmtree(out)
    if out.exists() and any(out.iterdir()):
        if not meta_path.exists():
            listing = sorted(p.name for p in out.iterdir())[:8]
            raise ConfigError(
                f"{out} already holds something that is not a usim.collect output ({listing}); "
                "choose another out= or pass overwrite=true to delete it"
            )
        old = json.loads(meta_path.read_text())["fingerprint"]
        if old != fingerprint:
            diff = sorted(k for k in fingerprint if old.get(k) != fingerprint[k])
            hard = [k for k in diff if k in _MUST_MATCH]
            if hard or not cfg.resume:
                how = (
                    "overwrite=true"
                    if hard
                    else "resume=true to continue it with the new options, or overwrite=true"
                )
                raise ConfigError(f"{out} holds a different collection (differs in {diff}); pass {how}")
            shrunk = [t for t, n in old["plan"].items() if fingerprint["plan"].get(t, 0) < n]
            if shrunk:
                raise ConfigError(f"resume can add tasks or episodes, not remove them (fewer for {shrunk})")
            if (work / MERGED_MARKER).exists() and not list(work.glob("shard-*/segments/*/")):
                # The segments were deleted after the merge: nothing left to re-merge with new episodes.
                raise ConfigError(
                    f"{out} was merged and its segments removed (keep_shards=false); extend into a new out="
                )
            (work / MERGED_MARKER).unlink(missing_ok=True)
    work.mkdir(parents=True, exist_ok=True)
    write_json_atomic(meta_path, {"fingerprint": fingerprint, "config": asdict(cfg)})


def _progress(total: int, enabled: bool) -> tqdm:
    return tqdm(total=total, unit="ep", disable=not enabled, dynamic_ncols=True, desc="collect")


def _cpu_seconds(who: int) -> float:
    usage = resource.getrusage(who)
    return usage.ru_utime + usage.ru_stime


def _run_workers(
    cfg: CollectConfig, segments_dir: Path, todo: list[tuple[str, int, int]]
) -> tuple[float, int, float]:
    """Run ``todo`` over ``cfg.workers`` workers -> (frames/s, frames, worker CPU s).

    Raises WriteError / RuntimeError."""
    who = resource.RUSAGE_SELF if cfg.workers == 1 else resource.RUSAGE_CHILDREN
    cpu0 = _cpu_seconds(who)
    # Unique even for two runs of one process within a second (a resume right after a short run).
    run_id = time.strftime("%Y%m%d%H%M%S") + f"-{os.getpid()}-{uuid.uuid4().hex[:6]}"
    bar = _progress(len(todo), cfg.progress)
    frames = 0
    t0 = time.perf_counter()
    # The rate counts from the first frame report on, so worker start-up (imports, env build) is excluded.
    first: list[float] = []  # [time, frames] at the first report

    def rate(now: float) -> float:
        return (frames - first[1]) / max(now - first[0], 1e-9) if first else 0.0

    def on_event(kind: str, payload) -> None:
        nonlocal frames
        if kind == "frames":
            frames += payload
            now = time.perf_counter()
            if not first:
                first.extend([now, frames])
            bar.set_postfix(fps=f"{rate(now):.1f}", refresh=False)
        elif kind == "job":
            bar.update(1)

    try:
        if cfg.workers == 1:
            jobs = iter(todo)
            worker_loop(0, cfg, segments_dir, run_id, lambda: next(jobs, None), on_event)
        else:
            _run_spawned(cfg, segments_dir, run_id, todo, on_event)
    finally:
        bar.close()
    end = time.perf_counter()
    fps = rate(end) if first and end - first[0] > 1.0 else frames / max(end - t0, 1e-9)
    return fps, frames, _cpu_seconds(who) - cpu0


def _run_spawned(cfg, segments_dir: Path, run_id: str, todo, on_event) -> None:
    ctx = mp.get_context("spawn")
    job_q, event_q = ctx.Queue(), ctx.Queue()
    for item in todo:
        job_q.put(item)
    n = min(cfg.workers, max(1, len(todo)))
    for _ in range(n):
        job_q.put(None)
    procs = [
        ctx.Process(
            target=spawned_worker,
            args=(i, asdict(cfg), str(segments_dir), run_id, job_q, event_q),
            name=f"usim-collect-{i}",
        )
        for i in range(n)
    ]
    for p in procs:
        p.start()
    exited: set[int] = set()
    errors: list[str] = []
    try:
        while len(exited) < n:
            try:
                kind, wid, payload = event_q.get(timeout=1.0)
            except queue.Empty:
                for i, p in enumerate(procs):
                    if i not in exited and not p.is_alive():
                        exited.add(i)
                        if p.exitcode != 0 and not errors:
                            errors.append(f"worker {i} died (exit code {p.exitcode})")
                continue
            if kind == "exit":
                exited.add(wid)
            elif kind == "write_error":
                errors.append(payload)
                exited.add(wid)
            else:
                on_event(kind, payload)
    finally:
        for p in procs:
            p.join(timeout=30)
            if p.is_alive():
                p.terminate()
    if errors:
        if any("writing" in e or "saving" in e or "finalising" in e for e in errors):
            raise WriteError("; ".join(errors))
        raise RuntimeError("; ".join(errors) + " — rerun the same command to resume")


def _command_for(cfg: CollectConfig) -> str:
    defaults = asdict(CollectConfig())
    parts = [
        f"{k}={v}" for k, v in asdict(cfg).items() if v != defaults[k] and k not in ("overwrite", "resume")
    ]
    return "python -m usim.collect " + " ".join(p.replace(" ", "").replace("'", "") for p in parts)


def _merge_or_explain(out: Path, *args) -> list[EpisodeRecord]:
    try:
        return merge(out, *args)
    except OSError as err:
        raise WriteError(
            f"merging into {out} failed: {err!r}. The committed segments are intact; fix the cause (free "
            "disk space) and rerun the same command to merge."
        ) from None


def collect(cfg: CollectConfig, command: str = "") -> CollectResult:
    """Collect (this shard of) the plan into ``cfg.out``, resuming whatever was committed, then merge."""
    command = command or _command_for(cfg)
    if not cfg.out:
        raise ConfigError("out=<dir> is required")
    out = Path(cfg.out).resolve()
    quiet_codec_logs()
    source = make_source(cfg.source, cfg.image_size, cfg.noise)
    try:
        plan = episode_plan(cfg, source.catalogue())
    finally:
        source.close()
    jobs = all_jobs(plan)
    _prepare_out(out, cfg, _fingerprint(cfg, plan))
    work = out / WORK_DIR
    sdir = shard_dir(out, cfg.shard, cfg.num_shards)
    segments_dir = sdir / "segments"
    segments_dir.mkdir(parents=True, exist_ok=True)
    lock = open(sdir / "lock", "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise ConfigError(f"another usim.collect run is writing shard {cfg.shard} of {out}") from None
    try:
        removed = discard_uncommitted(segments_dir)
        if removed:
            print(f"discarded {len(removed)} unfinished segment(s) from an interrupted run; redoing them")
        records = load_records(work)
        done = finished_jobs(records, cfg.max_attempts, cfg.keep_failures)
        attempts = next_attempt(records)
        mine = shard_jobs(jobs, cfg.shard, cfg.num_shards)
        todo = [(j.task_id, j.index, attempts.get(j, 0)) for j in mine if j not in done]
        if len(todo) < len(mine):
            print(f"resuming: {len(mine) - len(todo)}/{len(mine)} episodes of this shard already done")
        rate, n_frames, cpu_s = 0.0, 0, 0.0
        if todo:
            try:
                rate, n_frames, cpu_s = _run_workers(cfg, segments_dir, todo)
            except WriteError as err:
                raise WriteError(
                    f"{err}\nThe unfinished segment was discarded; fix the cause (e.g. free disk space) and "
                    "rerun the same command to resume."
                ) from None
        records = load_records(work)
        done = finished_jobs(records, cfg.max_attempts, cfg.keep_failures)
        finished = sum(j in done for j in jobs)
        kept: list[EpisodeRecord] = []
        merged = (work / MERGED_MARKER).exists() and not todo
        any_kept = any(r.kept and r.job in set(jobs) for r in records)
        if finished == len(jobs) and cfg.merge and not merged and not any_kept:
            print("every attempt was dropped: nothing to merge (see the dropped-attempt counts below)")
        elif finished == len(jobs) and cfg.merge and not merged:
            with open(work / "merge.lock", "w") as mlock:
                fcntl.flock(mlock, fcntl.LOCK_EX)
                if not (work / MERGED_MARKER).exists():
                    kept = _merge_or_explain(
                        out,
                        work,
                        set(jobs),
                        records,
                        cfg.image_size,
                        cfg.test_fraction,
                        command,
                        cfg.keep_shards,
                    )
            merged = True
        elif finished < len(jobs):
            print(
                f"{finished}/{len(jobs)} episodes done over all shards; the merge runs once every shard has "
                "finished (then rerun any shard's command to merge)"
            )
        if merged and not kept:
            plan_jobs = set(jobs)
            kept = [r for r in records if r.kept and r.job in plan_jobs]
        return CollectResult(out, len(jobs), finished, merged, records, kept, rate, n_frames, cpu_s)
    finally:
        fcntl.flock(lock, fcntl.LOCK_UN)
        lock.close()


def summary(result: CollectResult) -> str:
    plan_jobs = {r.job for r in result.kept}
    kept = result.kept or [r for r in result.records if r.kept]
    relevant = [r for r in result.records if r.job in plan_jobs] if plan_jobs else result.records
    lines = [
        f"dataset: {result.out}  ({'merged' if result.merged else 'not merged yet'}; "
        f"{result.done}/{result.planned} jobs done)",
        table_ii(kept) if kept else "(no episode kept)",
        "",
        dropped_table(relevant),
    ]
    if result.frames_per_s:
        cpu_ms = 1000 * result.cpu_s_this_run / max(result.frames_this_run, 1)
        lines.append(f"\nthis run: {result.frames_per_s:.1f} frames/s, {cpu_ms:.0f} CPU ms per frame")
    return "\n".join(lines)


def usage() -> str:
    from usim.collect.config import PRESETS

    defaults = asdict(CollectConfig())
    lines = [
        "usage: python -m usim.collect preset=<name> out=<dir> [workers=<n>] [key=value ...]",
        "presets:",
        *(f"  {name:<11} {p.description}" for name, p in PRESETS.items()),
        "options (default):",
        *(f"  {k}={v}" for k, v in defaults.items() if k not in ("preset", "out")),
        "see docs/usim_collect.md",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from usim.collect.config import parse_overrides

    argv = sys.argv[1:] if argv is None else argv
    if not argv or any(a in ("-h", "--help", "help") for a in argv):
        print(usage())
        return 0 if argv else 2
    try:
        cfg = parse_overrides(argv)
        result = collect(cfg, command="python -m usim.collect " + " ".join(argv))
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except WriteError as err:
        print(f"write error: {err}", file=sys.stderr)
        return 3
    except RuntimeError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    print(summary(result))
    return 0 if result.merged or result.done < result.planned else 1
