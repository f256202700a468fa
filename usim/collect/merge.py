"""Merge committed segments into the final dataset with lerobot's own aggregation, then add our meta files.

Merging goes into a temporary folder first and moves into place at the end, so a kill mid-merge leaves
the segments intact and the next run simply merges again.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from dataclasses import asdict
from pathlib import Path

from usim.collect.card import dataset_card
from usim.collect.features import modality_json
from usim.collect.jobs import EpisodeRecord, Job, write_json_atomic

MERGED_MARKER = "merged.json"
DATASET_REPO_ID = "usim/usim"
_DATASET_ENTRIES = ("meta", "data", "videos", "README.md")


def split_episodes(kept: list[EpisodeRecord], test_fraction: float) -> dict[str, list[int]]:
    """Deterministic split by episode within each task: a stable hash of (task, slot) orders each task's
    episodes, the first ``round(test_fraction * n)`` go to test. Independent of worker scheduling."""
    by_task: dict[str, list[tuple[str, int]]] = {}
    for i, r in enumerate(kept):
        key = hashlib.sha256(f"split/{r.task_id}/{r.index}".encode()).hexdigest()
        by_task.setdefault(r.task_id, []).append((key, i))
    test: list[int] = []
    for items in by_task.values():
        items.sort()
        test += [i for _, i in items[: round(test_fraction * len(items))]]
    test_set = set(test)
    return {"train": [i for i in range(len(kept)) if i not in test_set], "test": sorted(test)}


def merge(
    out: Path,
    work: Path,
    plan_jobs: set[Job],
    records: list[EpisodeRecord],
    image_size: int,
    test_fraction: float,
    command: str,
    keep_shards: bool,
) -> list[EpisodeRecord]:
    """Build ``out`` from every committed segment; returns the kept records in merged episode order."""
    from lerobot.datasets.aggregate import aggregate_datasets
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    kept = [r for r in records if r.kept and r.job in plan_jobs]
    seen: set[Job] = set()
    for r in kept:
        if r.job in seen:
            raise RuntimeError(
                f"episode {r.task_id}/{r.index} was committed twice; the work folder is corrupt"
            )
        seen.add(r.job)
    if not kept:
        raise RuntimeError("no episode was kept: nothing to merge (see the dropped-attempt counts)")
    segment_dirs = {p.name: p.parent for p in work.glob("shard-*/segments/*") if p.is_dir()}
    segments = sorted({r.segment for r in kept})  # type: ignore[arg-type]
    missing = [s for s in segments if s not in segment_dirs]
    if missing:
        raise RuntimeError(f"segment datasets missing from {work}: {missing[:5]} ...")
    order = {s: i for i, s in enumerate(segments)}
    kept.sort(key=lambda r: (order[r.segment], r.segment_episode_index))

    tmp = work / "merge_tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    aggregate_datasets(
        repo_ids=[f"usim/{s}" for s in segments],
        aggr_repo_id=DATASET_REPO_ID,
        roots=[segment_dirs[s] / s for s in segments],
        aggr_root=tmp,
        # one file per segment: appending re-reads and rewrites the growing mp4/parquet for every segment
        # (quadratic; 11 of the 910-episode collection's 30 min). Readers index files per episode anyway.
        concatenate_videos=False,
        concatenate_data=False,
    )
    meta = LeRobotDatasetMetadata(DATASET_REPO_ID, root=tmp)
    if meta.total_episodes != len(kept):
        raise RuntimeError(f"merged {meta.total_episodes} episodes, expected {len(kept)}")
    episodes = meta.episodes
    lengths = [int(x) for x in episodes["length"]]
    for i, r in enumerate(kept):
        if lengths[i] != r.num_frames:
            raise RuntimeError(f"merged episode {i} has {lengths[i]} frames, its record says {r.num_frames}")
        for key in meta.video_keys:  # every frame has its video frame: no drift between data and video
            span = float(episodes[f"videos/{key}/to_timestamp"][i]) - float(
                episodes[f"videos/{key}/from_timestamp"][i]
            )
            if abs(span * meta.fps - r.num_frames) > 0.5:
                raise RuntimeError(
                    f"merged episode {i}: {key} holds {span * meta.fps:.1f} frames, not {r.num_frames}"
                )

    split = split_episodes(kept, test_fraction)
    split_of = {i: name for name, idx in split.items() for i in idx}
    with open(tmp / "meta" / "usim_episodes.jsonl", "w") as f:
        for i, r in enumerate(kept):
            row = {"episode_index": i, **asdict(r), "split": split_of[i]}
            for k in ("kept", "segment", "segment_episode_index"):
                row.pop(k)
            f.write(json.dumps(row) + "\n")
    write_json_atomic(tmp / "meta" / "split.json", split)
    write_json_atomic(tmp / "meta" / "modality.json", modality_json(image_size))
    (tmp / "README.md").write_text(dataset_card(kept, records, split, command))

    for name in _DATASET_ENTRIES:
        target = out / name
        if target.is_dir():
            shutil.rmtree(target)
        elif target.exists():
            target.unlink()
        if (tmp / name).exists():
            os.replace(tmp / name, target)
    shutil.rmtree(tmp, ignore_errors=True)
    write_json_atomic(
        work / MERGED_MARKER, {"episodes": len(kept), "frames": sum(r.num_frames for r in kept)}
    )
    if not keep_shards:
        for s in segments:
            shutil.rmtree(segment_dirs[s] / s, ignore_errors=True)
    return kept
