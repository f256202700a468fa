"""Tally closed-loop trials straight from ``trials.jsonl`` files, without sim_eval's metrics code.

``python scripts/tally_trials.py [--expect N] <eval folder or trials.jsonl> [...]`` prints, per task and
per category, successes / trials with a Wilson 95 % interval, how the misses ended and the final distances.
It is the independent check of the tables that sim_eval and the study report write (docs/study/levers.md
quotes it): it reads only the raw per-trial records. ``--expect N`` (the planned trials per task) makes a
task with fewer records an error, so an unfinished run is never tallied as if it were whole.
"""

from __future__ import annotations

import json
import math
import sys
from collections import Counter, defaultdict
from pathlib import Path

CATEGORIES = ("navigation", "grasping", "transport", "tracking")


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval (Wilson 1927), computed here on its own formula."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def load(paths: list[str]) -> list[dict]:
    rows = []
    for arg in paths:
        path = Path(arg)
        path = path / "trials.jsonl" if path.is_dir() else path
        if not path.is_file():
            raise SystemExit(f"no trials file at {path}")
        rows += [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    keys = Counter((r["task_id"], r["trial"]) for r in rows)
    dup = [k for k, c in keys.items() if c > 1]
    if dup:
        raise SystemExit(f"trials recorded twice (pass each run once): {dup[:5]}")
    return rows


def fmt(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{k}/{n} = {100 * k / max(n, 1):.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__)
        return 2
    expect = 0
    if argv[0] == "--expect":
        expect, argv = int(argv[1]), argv[2:]
    rows = load(argv)
    by_task: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        by_task[r["task_id"]].append(r)
    short = {t: len(rs) for t, rs in by_task.items() if len(rs) < expect}
    if short:
        raise SystemExit(f"fewer than the {expect} planned trials on disk: {short}")
    print(
        "| task | SR [Wilson 95 %] | stage reached | SPL of successes | misses ended | final distance (m) |"
    )
    print("|---|---|---|---|---|---|")
    for task, rs in by_task.items():
        k = sum(bool(r["success"]) for r in rs)
        stage = sum(bool(r.get("stage_success")) for r in rs)
        spl = ", ".join(f"{r['spl']:.2f}" for r in rs if r["success"])
        ends = Counter(r.get("failure") or "?" for r in rs if not r["success"])
        dist = sorted(r["final_target_distance"] for r in rs)
        print(
            f"| {task} | {fmt(k, len(rs))} | {stage}/{len(rs)} | {spl} | "
            f"{', '.join(f'{c} {e}' for e, c in ends.items())} | {dist[0]:.1f}–{dist[-1]:.1f} |"
        )
    total_k = total_n = 0
    for cat in CATEGORIES:
        rs = [r for r in rows if r["category"] == cat]
        if rs:
            k = sum(bool(r["success"]) for r in rs)
            total_k, total_n = total_k + k, total_n + len(rs)
            print(f"| **{cat}** | {fmt(k, len(rs))} | | | | |")
    print(f"| **overall** | {fmt(total_k, total_n)} | | | | |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
