"""Counts in the paper's Table II layout, for the terminal summary and the dataset card."""

from __future__ import annotations

import numpy as np

from usim.collect.config import CATEGORIES
from usim.collect.jobs import EpisodeRecord


def category_rows(records: list[EpisodeRecord]) -> list[tuple[str, int, int, float, float]]:
    """(category, frames, episodes, mean duration s, std duration s) per category, then the total."""
    rows = []
    for category in (*CATEGORIES, "total"):
        sel = [r for r in records if category == "total" or r.category == category]
        if not sel:
            continue
        durations = np.array([r.duration_s for r in sel])
        rows.append((category, sum(r.num_frames for r in sel), len(sel), durations.mean(), durations.std()))
    return rows


def _frames(n: int) -> str:
    return f"{n / 1000:.1f}K" if n >= 10_000 else f"{n:,}"


def table_ii(records: list[EpisodeRecord]) -> str:
    """Markdown table: Category | Total frames | Episodes | Average duration (mean ± std)."""
    rows = category_rows(records)
    total = rows[-1][1] if rows else 0
    lines = ["| Category | Total frames | Episodes | Average duration |", "|---|---|---|---|"]
    for category, frames, episodes, mean, std in rows:
        share = f" ({100 * frames / total:.1f}%)" if category != "total" and total else ""
        name = "**Total**" if category == "total" else category.capitalize()
        lines.append(f"| {name} | {_frames(frames)}{share} | {episodes} | {mean:.1f} ± {std:.1f} s |")
    return "\n".join(lines)


def dropped_table(records: list[EpisodeRecord]) -> str:
    reasons: dict[tuple[str, str], int] = {}
    for r in records:
        if not r.kept:
            key = (r.category, r.failure or "?")
            reasons[key] = reasons.get(key, 0) + 1
    if not reasons:
        return "No attempt was dropped."
    lines = ["| Category | Reason | Dropped attempts |", "|---|---|---|"]
    lines += [f"| {c} | {why} | {n} |" for (c, why), n in sorted(reasons.items())]
    return "\n".join(lines)


def dataset_card(
    kept: list[EpisodeRecord], all_records: list[EpisodeRecord], split: dict[str, list[int]], command: str
) -> str:
    """README.md of the dataset folder."""
    n_train, n_test = len(split["train"]), len(split["test"])
    by_index = {i: r for i, r in enumerate(kept)}
    train_frames = sum(by_index[i].num_frames for i in split["train"])
    test_frames = sum(by_index[i].num_frames for i in split["test"])
    tasks: dict[str, list[EpisodeRecord]] = {}
    for r in kept:
        tasks.setdefault(r.task_id, []).append(r)
    task_lines = [
        "| Task | Category | Scene | Episodes | Frames | Unsuccessful (kept) |",
        "|---|---|---|---|---|---|",
    ]
    for task_id, rs in tasks.items():
        failed = sum(not r.success for r in rs)
        task_lines.append(
            f"| {task_id} | {rs[0].category} | {rs[0].scene} | {len(rs)} | {sum(r.num_frames for r in rs):,} "
            f"| {failed} |"
        )
    return f"""---
license: apache-2.0
task_categories: [robotics]
tags: [LeRobot, underwater, usim, bluerov2]
configs:
- config_name: default
  data_files: data/*/*.parquet
---
# USIM dataset

Underwater manipulation, navigation, transport and tracking demonstrations of a BlueROV2 Heavy
(Alpha-5 arm on grasping/transport tasks, a stereo pair on navigation/tracking), recorded from
noise-injected ground-truth experts in the USIM MuJoCo simulator. LeRobot v3.0 at 10 fps.

Generated with:

```
{command}
```

## Counts (the paper's Table II layout)

{table_ii(kept)}

Split (by episode within each task, `meta/split.json`): train {n_train} episodes
({train_frames:,} frames), test {n_test} episodes ({test_frames:,} frames).

## Dropped attempts (expert failure, physics blow-up; retried with a fresh seed)

{dropped_table(all_records)}

## Per task

{chr(10).join(task_lines)}

## Columns

- `observation.images.ego`, `observation.images.wrist`: h264 video. Stereo robots store the left camera
  in the `ego` slot and the right one in the `wrist` slot (`meta/modality.json`, `usim.camera_slots`).
- `observation.state` (29): joint_pos 0:5, pwm 5:13, joint_v 13:18, dvl_v 18:21, imu_av 21:24,
  imu_la 24:27, pressure 27:28, dvl_h 28:29.
- `action` (13): the expert's clean command at this frame (the label); `action_executed` (13): what was
  sent to the simulator (differs while noise is injected). Both in [-1, 1]: 5 joint targets, 8 thrusters.
- `observation.target_pose` (6): the CAP label, target pose in the robot body frame (x, y, z, roll,
  pitch, yaw).
- `task`: the language instruction.

Per-episode metadata (task id, category, scene, seed, duration, path length, shortest path length,
success, split) is in `meta/usim_episodes.jsonl`, keyed by `episode_index`.
"""
