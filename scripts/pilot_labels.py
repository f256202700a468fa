"""Relabel a USIM dataset for the ``damped`` control mode: ``python scripts/pilot_labels.py SRC DST``.

Each frame's thruster commands (``action`` and ``action_executed``) become the pilot commands that the
damped vehicle's flight controller turns back into them, given that frame's state
(``usim.robot.control_modes.DampedControl.pilot``). The joint targets, states, images and splits are
SRC's: the videos are symlinked, the data files rewritten, the per-episode action stats recomputed with
lerobot's ``get_feature_stats`` (what ``split_stats`` pools) and ``stats.json`` aggregated from them.
``meta/control_mode.json`` records the mode and its gains, so an evaluation knows to drive the vehicle in
it. DST is written under a temporary name and renamed when complete: never half a dataset.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from usim.robot.control_modes import DampedControl
from usim.sensors.layout import ACTION_FIELDS

RELABELLED = ("action", "action_executed")
CONTROL_FILE = "meta/control_mode.json"


def relabel(actions: np.ndarray, states: np.ndarray, control: DampedControl) -> np.ndarray:
    out = np.array(actions, dtype=np.float32, copy=True)
    pwm = ACTION_FIELDS["pwm"]
    for i in range(len(out)):
        out[i, pwm] = control.pilot(out[i, pwm], states[i])
    return out


def _rewrite_data(src: Path, dst: Path, control: DampedControl) -> dict[int, dict[str, np.ndarray]]:
    """Rewrite every data file; return each episode's relabelled arrays (for its stats)."""
    per_episode: dict[int, dict[str, list[np.ndarray]]] = {}
    for path in sorted((src / "data").rglob("*.parquet")):
        table = pq.read_table(path)
        states = np.asarray(table["observation.state"].to_pylist(), dtype=np.float32)
        episodes = np.asarray(table["episode_index"].to_pylist())
        for key in RELABELLED:
            if key not in table.column_names:
                continue
            new = relabel(np.asarray(table[key].to_pylist(), dtype=np.float32), states, control)
            col = table.column_names.index(key)
            table = table.set_column(
                col, table.schema.field(key), pa.array(new.tolist(), table.schema.field(key).type)
            )
            for ep in np.unique(episodes):
                per_episode.setdefault(int(ep), {}).setdefault(key, []).append(new[episodes == ep])
        out = dst / path.relative_to(src)
        out.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, out)
    return {ep: {k: np.concatenate(v) for k, v in d.items()} for ep, d in per_episode.items()}


def _rewrite_episode_stats(src: Path, dst: Path, arrays: dict[int, dict[str, np.ndarray]]) -> None:
    from lerobot.datasets.compute_stats import get_feature_stats

    for path in sorted((src / "meta" / "episodes").rglob("*.parquet")):
        table = pq.read_table(path)
        index = table["episode_index"].to_pylist()
        for key in RELABELLED:
            stats = [get_feature_stats(arrays[ep][key], axis=0, keepdims=False) for ep in index]
            for stat in stats[0]:
                name = f"stats/{key}/{stat}"
                if name not in table.column_names:
                    continue
                field = table.schema.field(name)
                values = [np.asarray(s[stat]).reshape(-1).tolist() for s in stats]
                table = table.set_column(table.column_names.index(name), field, pa.array(values, field.type))
        out = dst / path.relative_to(src)
        out.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, out)


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        raise SystemExit("usage: python scripts/pilot_labels.py SRC DST")
    src, dst = Path(argv[0]).resolve(), Path(argv[1]).resolve()
    if not (src / "meta" / "info.json").exists():
        raise SystemExit(f"{src} is not a LeRobot dataset (no meta/info.json)")
    if dst.exists():
        raise SystemExit(f"{dst} exists; remove it first")
    tmp = dst.with_name(dst.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    control = DampedControl()
    arrays = _rewrite_data(src, tmp, control)
    _rewrite_episode_stats(src, tmp, arrays)
    for entry in (src / "meta").iterdir():
        if entry.name not in ("episodes", "stats.json"):
            target = tmp / "meta" / entry.name
            (shutil.copytree if entry.is_dir() else shutil.copy2)(entry, target)
    for entry in src.iterdir():
        if entry.name not in ("data", "meta"):
            (tmp / entry.name).symlink_to(entry.resolve())
    stats = json.loads((src / "meta" / "stats.json").read_text())
    pooled = _pool_all(tmp)
    for key in RELABELLED:
        if key in pooled:
            stats[key] = {k: np.asarray(v).tolist() for k, v in pooled[key].items()}
    (tmp / "meta" / "stats.json").write_text(json.dumps(stats, indent=2))
    (tmp / CONTROL_FILE).write_text(
        json.dumps({"control_mode": "damped", "gains": control.gains.tolist(), "source": str(src)}, indent=2)
    )
    os.replace(tmp, dst)
    print(
        f"{dst}: {sum(len(a['action']) for a in arrays.values())} frames of {len(arrays)} episodes relabelled"
    )
    return 0


def _pool_all(root: Path) -> dict:
    """The relabelled features' stats over every episode, pooled as lerobot pooled ``stats.json``."""
    from lerobot.datasets.compute_stats import aggregate_stats
    from lerobot.datasets.io_utils import load_nested_dataset
    from lerobot.datasets.utils import EPISODES_DIR

    table = load_nested_dataset(root / EPISODES_DIR)
    per_episode = []
    columns = [c for c in table.column_names if c.startswith("stats/") and c.split("/")[1] in RELABELLED]
    for row in table.select_columns(columns):
        ep: dict = {}
        for col, value in row.items():
            _, feature, stat = col.split("/", 2)
            ep.setdefault(feature, {})[stat] = np.asarray(value)
        per_episode.append(ep)
    return aggregate_stats(per_episode)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
