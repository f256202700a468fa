"""The collection's merge: lerobot's ``aggregate_datasets`` appending every segment to one growing file (its
default) against one file per segment (what ``usim.collect`` does), on the committed segments of a real
collection.

    .venv/bin/python benchmarks/bench_merge.py outputs/study/data-<hash>/.usim_collect [--segments 16 48]

Appending re-reads and rewrites the growing mp4 and parquet files for every segment, so its cost grows
with the square of the segment count; copying grows linearly. Each row merges the first N segments (in
the collector's order) into a temporary folder, which is deleted afterwards; the segments are only read.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path


def merge_seconds(segments: list[Path], concatenate: bool) -> float:
    from lerobot.datasets.aggregate import aggregate_datasets

    with tempfile.TemporaryDirectory(dir=segments[0].parents[2]) as tmp:
        t0 = time.perf_counter()
        aggregate_datasets(
            repo_ids=[f"usim/{s.name}" for s in segments],
            aggr_repo_id="usim/bench",
            roots=segments,
            aggr_root=Path(tmp) / "merged",
            concatenate_videos=concatenate,
            concatenate_data=concatenate,
        )
        seconds = time.perf_counter() - t0
        shutil.rmtree(Path(tmp) / "merged", ignore_errors=True)
    return seconds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("work", type=Path, help="a collection's .usim_collect folder with committed segments")
    parser.add_argument("--segments", type=int, nargs="+", default=[16, 48])
    args = parser.parse_args(argv)
    from usim.collect.jobs import load_committed

    committed = [(m.with_suffix(""), rec) for m, rec in load_committed(args.work)]
    segments = [d for d, _ in committed if (d / "meta" / "info.json").is_file()]
    if len(segments) < max(args.segments):
        print(
            f"{args.work} holds {len(segments)} segment datasets, fewer than {max(args.segments)}",
            file=sys.stderr,
        )
        return 2
    frames = {d: sum(r["num_frames"] for r in rec["records"]) for d, rec in committed}
    print(f"load avg {os.getloadavg()[0]:.1f}; {len(segments)} segments in {args.work}")
    print(
        f"{'segments':>8} {'episodes':>8} {'frames':>8} {'append s':>9} {'copy s':>7} {'append / copy':>13}"
    )
    for n in args.segments:
        chosen = segments[:n]
        episodes = sum(len(rec["records"]) for d, rec in committed if d in chosen)
        append, copy = merge_seconds(chosen, True), merge_seconds(chosen, False)
        nframes = sum(frames[d] for d in chosen)
        print(f"{n:>8} {episodes:>8} {nframes:>8} {append:>9.1f} {copy:>7.1f} {append / copy:>13.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
