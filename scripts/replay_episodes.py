"""Replay recorded collection episodes from their seeds and compare frame count and path length with the
record: is a collection reproducible under this install (e.g. another MuJoCo release), and is a segment
written just before a worker crash intact?

    python scripts/replay_episodes.py outputs/study/data-d9150ac54a --tasks GotoChargeStation PickRed-Shallow
    python scripts/replay_episodes.py outputs/study/data-d9150ac54a --segments 'seg-*-w01-00065' --per-task 3
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import mujoco

from usim.collect.usim_source import UsimSource


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data", type=Path, help="a collection folder (holds .usim_collect/)")
    ap.add_argument("--tasks", nargs="*", default=None, help="task ids (default: every task recorded)")
    ap.add_argument("--segments", default="seg-*", help="glob of segment names to read records from")
    ap.add_argument("--per-task", type=int, default=2, help="kept episodes replayed per task")
    ap.add_argument("--image-size", type=int, default=64)
    args = ap.parse_args()

    files = sorted((args.data / ".usim_collect").glob(f"shard-*/segments/{args.segments}.json"))
    if not files:
        raise SystemExit(f"no segment records matching {args.segments!r} under {args.data / '.usim_collect'}")
    records = [r for f in files for r in json.loads(f.read_text())["records"] if r["kept"]]
    tasks = args.tasks or sorted({r["task_id"] for r in records})
    src = UsimSource(image_size=args.image_size, noise=True)
    print(f"mujoco {mujoco.__version__}\n")
    print("| segment | task | index | recorded frames, path (m) | replayed frames, path (m) | same |")
    print("|---|---|---|---|---|---|")
    for task in tasks:
        for r in [r for r in records if r["task_id"] == task][: args.per_task]:
            out = src.run_episode(r["task_id"], r["seed"], lambda frame: None)
            same = out.num_frames == r["num_frames"] and out.path_length == r["path_length"]
            print(
                f"| {r['segment']} | {task} | {r['index']} | {r['num_frames']}, {r['path_length']:.6f} "
                f"| {out.num_frames}, {out.path_length:.6f} | {'yes' if same else 'no'} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
