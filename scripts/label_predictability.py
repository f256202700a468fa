"""How much of each body-wrench axis of a dataset's action label the target pose predicts.

``python scripts/label_predictability.py DATA [DATA ...] --tasks FollowBoat GotoChargeStation``

For each task, its frames' labels (``action``'s thruster commands) are mapped through the simulator's
thrust allocation to the body wrench (X Y Z K M N); a ridge regression on 400 random tanh features of the
target pose (``observation.target_pose``, with its bearing and distance) is fitted on the task's train
episodes and scored on its test episodes (``meta/split.json``). Test R² per axis and dataset: what a policy
that finds the target (the CAP head) could at best get from it alone. Used to compare a dataset with its
``scripts/pilot_labels.py`` relabelling (docs/study/levers.md, twenty-second sitting).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from usim.robot.allocation import ThrustAllocator
from usim.sensors.layout import ACTION_FIELDS

AXES = "XYZKMN"


def task_frames(root: Path, task: str) -> dict[str, np.ndarray]:
    records = [json.loads(line) for line in (root / "meta" / "usim_episodes.jsonl").read_text().splitlines()]
    episodes = {r.get("episode_index", i) for i, r in enumerate(records) if r["task_id"] == task}
    if not episodes:
        raise SystemExit(f"no episode of {task!r} in {root}")
    rows: dict[str, list] = {"action": [], "target": [], "episode": []}
    for path in sorted((root / "data").rglob("*.parquet")):
        table = pq.read_table(
            path, columns=["action", "observation.target_pose", "episode_index"]
        ).to_pydict()
        for a, t, e in zip(table["action"], table["observation.target_pose"], table["episode_index"]):
            if e in episodes:
                rows["action"].append(a), rows["target"].append(t), rows["episode"].append(e)
    return {k: np.asarray(v) for k, v in rows.items()}


def features(target: np.ndarray, train: np.ndarray, width: int = 400, seed: int = 0) -> np.ndarray:
    bearing = np.arctan2(target[:, 1], target[:, 0])
    x = np.column_stack(
        [target, np.sin(bearing), np.cos(bearing), bearing, np.linalg.norm(target[:, :3], axis=1)]
    )
    x = (x - x[train].mean(0)) / (x[train].std(0) + 1e-9)
    proj = np.random.default_rng(seed).normal(0.0, 1.0, (x.shape[1], width))
    return np.column_stack([np.tanh(x @ proj), x, np.ones(len(x))])


def test_r2(f: np.ndarray, y: np.ndarray, train: np.ndarray, ridge: float = 0.1) -> float:
    w = np.linalg.solve(f[train].T @ f[train] + ridge * np.eye(f.shape[1]), f[train].T @ y[train])
    pred, test = f[~train] @ w, y[~train]
    return float(1.0 - np.mean((pred - test) ** 2) / np.var(test))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("data", nargs="+", type=Path)
    ap.add_argument("--tasks", nargs="+", required=True)
    args = ap.parse_args()
    alloc = ThrustAllocator()
    pwm = ACTION_FIELDS["pwm"]
    for task in args.tasks:
        for root in args.data:
            rows = task_frames(root, task)
            train = np.isin(rows["episode"], json.loads((root / "meta" / "split.json").read_text())["train"])
            wrench = np.array([alloc.wrench(a[pwm]) for a in rows["action"]])
            f = features(rows["target"], train)
            r2 = " ".join(f"{n} {test_r2(f, wrench[:, i], train):.2f}" for i, n in enumerate(AXES))
            print(f"{task} ({len(train)} frames, {int((~train).sum())} test) {root.name}: {r2}")


if __name__ == "__main__":
    main()
