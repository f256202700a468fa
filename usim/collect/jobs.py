"""The job list, the on-disk record of finished work, and the segment commit protocol.

An episode is done only once the segment dataset holding it has been finalised (lerobot keeps its parquet
writers open until ``finalize()``, so a killed writer leaves files without footers) and the segment's
manifest has been renamed into place. Resuming deletes every segment folder that has no manifest and
redoes its episodes; nothing half-written is ever merged, and nothing is run twice once committed.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

from usim.seeds import collection_seed

WORK_DIR = ".usim_collect"
_ATTEMPT_STRIDE = 1_000_000  # attempt a of slot i draws seed (i + a * stride): never another slot's seed


@dataclass(frozen=True, order=True)
class Job:
    task_id: str
    index: int

    def seed(self, attempt: int, base: int) -> int:
        if self.index >= _ATTEMPT_STRIDE:
            raise ValueError(f"episode index must be < {_ATTEMPT_STRIDE}")
        return collection_seed(self.task_id, self.index + attempt * _ATTEMPT_STRIDE, base)


@dataclass
class EpisodeRecord:
    """What is known about one finished attempt; kept attempts also name where their frames live."""

    task_id: str
    index: int
    attempt: int
    seed: int
    category: str
    scene: str
    robot: str
    instruction: str
    success: bool
    failure: str | None
    kept: bool
    num_frames: int
    duration_s: float
    path_length: float
    shortest_path_length: float
    segment: str | None = None  # segment dataset folder name (kept episodes)
    segment_episode_index: int | None = None

    @property
    def job(self) -> Job:
        return Job(self.task_id, self.index)


def all_jobs(plan: dict[str, int]) -> list[Job]:
    return [Job(task, i) for task, n in plan.items() for i in range(n)]


def shard_jobs(jobs: list[Job], shard: int, num_shards: int) -> list[Job]:
    """Round-robin over the sorted job list: disjoint, covering, independent of worker count."""
    return sorted(jobs)[shard::num_shards]


def shard_dir(out: Path, shard: int, num_shards: int) -> Path:
    return out / WORK_DIR / f"shard-{shard:03d}-of-{num_shards:03d}"


def write_json_atomic(path: Path, obj) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def commit_segment(segments_dir: Path, name: str, records: list[EpisodeRecord], has_dataset: bool) -> None:
    write_json_atomic(
        segments_dir / f"{name}.json",
        {"segment": name, "dataset": name if has_dataset else None, "records": [asdict(r) for r in records]},
    )


def load_committed(work: Path) -> list[tuple[Path, dict]]:
    """Every committed segment manifest under the work folder (all shards)."""
    found = []
    for manifest in sorted(work.glob("shard-*/segments/*.json")):
        with open(manifest) as f:
            found.append((manifest, json.load(f)))
    return found


def load_records(work: Path) -> list[EpisodeRecord]:
    return [EpisodeRecord(**r) for _, m in load_committed(work) for r in m["records"]]


def discard_uncommitted(segments_dir: Path) -> list[str]:
    """Delete segment folders whose manifest never landed (a killed or failed writer) and stray temps."""
    removed = []
    if not segments_dir.exists():
        return removed
    for entry in sorted(segments_dir.iterdir()):
        if entry.is_dir() and not (segments_dir / f"{entry.name}.json").exists():
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry.name)
        elif ".json.tmp" in entry.name:
            entry.unlink(missing_ok=True)
    return removed


def finished_jobs(records: list[EpisodeRecord], max_attempts: int, keep_failures: bool) -> dict[Job, int]:
    """Done jobs -> attempts used. A job is done once an attempt was kept, every allowed attempt was
    dropped, or (``keep_failures``) any attempt finished."""
    attempts: dict[Job, int] = {}
    kept: set[Job] = set()
    for r in records:
        attempts[r.job] = max(attempts.get(r.job, 0), r.attempt + 1)
        if r.kept:
            kept.add(r.job)
    return {j: a for j, a in attempts.items() if j in kept or a >= max_attempts or keep_failures}


def next_attempt(records: list[EpisodeRecord]) -> dict[Job, int]:
    out: dict[Job, int] = {}
    for r in records:
        out[r.job] = max(out.get(r.job, 0), r.attempt + 1)
    return out
