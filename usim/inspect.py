"""``python -m usim.inspect <dataset dir> episode=K out=<file.png>``: look at one recorded episode.

Writes a contact sheet (frames from both camera slots over time, and plots of state, label vs executed
action, and the CAP target) to ``out`` and the episode's two cameras side by side as ``out`` with ``.mp4``.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("HF_HUB_OFFLINE", "1")

_USAGE = "usage: python -m usim.inspect <dataset dir> episode=K out=<file.png> [columns=8]"


def load_episode(root: Path, episode: int) -> dict:
    """Every frame of one episode as arrays: images (T, H, W, 3) uint8 per slot, vectors (T, D)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("usim/usim", root=root, episodes=[episode])
    if len(ds) == 0:
        raise ValueError(f"episode {episode} has no frames")
    items = [ds[i] for i in range(len(ds))]
    out: dict = {"task": items[0]["task"], "names": {k: ds.meta.names.get(k) for k in ds.meta.features}}
    for key in ("observation.images.ego", "observation.images.wrist"):
        frames = np.stack([it[key].numpy() for it in items])  # (T, 3, H, W) float in [0, 1]
        out[key] = (frames.transpose(0, 2, 3, 1) * 255).round().astype(np.uint8)
    for key in ("observation.state", "action", "action_executed", "observation.target_pose"):
        out[key] = np.stack([it[key].numpy() for it in items])
    out["time"] = np.array([float(it["timestamp"]) for it in items])
    return out


def episode_meta(root: Path, episode: int) -> dict:
    path = root / "meta" / "usim_episodes.jsonl"
    if path.exists():
        for line in path.read_text().splitlines():
            row = json.loads(line)
            if row["episode_index"] == episode:
                return row
    return {}


def contact_sheet(ep: dict, meta: dict, path: Path, columns: int = 8) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(ep["time"])
    picks = np.linspace(0, n - 1, min(columns, n)).round().astype(int)
    fig = plt.figure(figsize=(2 * len(picks), 2 * 2 + 3 * 2.4), constrained_layout=True)
    grid = fig.add_gridspec(5, len(picks), height_ratios=[1, 1, 1.2, 1.2, 1.2])
    for row, key in enumerate(("observation.images.ego", "observation.images.wrist")):
        for col, t in enumerate(picks):
            ax = fig.add_subplot(grid[row, col])
            ax.imshow(ep[key][t])
            ax.set_xticks([]), ax.set_yticks([])
            if row == 0:
                ax.set_title(f"t={ep['time'][t]:.1f}s", fontsize=8)
            if col == 0:
                ax.set_ylabel(key.rsplit(".", 1)[-1])
    time = ep["time"]
    ax = fig.add_subplot(grid[2, :])
    state = ep["observation.state"]
    for name, sl in (("joint_pos", slice(0, 5)), ("dvl_v", slice(18, 21)), ("imu_av", slice(21, 24))):
        for i in range(sl.start, sl.stop):
            ax.plot(time, state[:, i], lw=0.8, label=f"{name}[{i - sl.start}]")
    ax.set_ylabel("state"), ax.legend(ncol=11, fontsize=6, loc="upper right")
    ax = fig.add_subplot(grid[3, :])
    for i in range(13):
        line = ax.plot(
            time,
            ep["action"][:, i],
            lw=0.9,
            label=("joint" if i < 5 else "pwm") + f"[{i % 5 if i < 5 else i - 5}]",
        )
        ax.plot(time, ep["action_executed"][:, i], lw=0.6, ls="--", color=line[0].get_color())
    ax.set_ylabel("action (—) / executed (--)"), ax.legend(ncol=13, fontsize=6, loc="upper right")
    ax = fig.add_subplot(grid[4, :])
    for i, name in enumerate(("x", "y", "z", "roll", "pitch", "yaw")):
        ax.plot(time, ep["observation.target_pose"][:, i], lw=0.9, label=name)
    ax.set_ylabel("target (robot frame)"), ax.set_xlabel("time [s]"), ax.legend(ncol=6, fontsize=7)
    title = f"{meta.get('task_id', '?')}  seed {meta.get('seed', '?')}  success {meta.get('success', '?')}"
    fig.suptitle(f"{title}\n{ep['task']}", fontsize=10)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def write_video(ep: dict, path: Path) -> None:
    import imageio.v2 as imageio

    frames = np.concatenate([ep["observation.images.ego"], ep["observation.images.wrist"]], axis=2)
    pad = (-frames.shape[1]) % 16, (-frames.shape[2]) % 16  # macro-block friendly size for h264 players
    frames = np.pad(frames, ((0, 0), (0, pad[0]), (0, pad[1]), (0, 0)))
    with imageio.get_writer(path, fps=10, codec="libx264", macro_block_size=1, quality=8) as writer:
        for frame in frames:
            writer.append_data(frame)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    positional = [a for a in argv if "=" not in a]
    opts = dict(a.split("=", 1) for a in argv if "=" in a)
    unknown = set(opts) - {"episode", "out", "columns"}
    if len(positional) != 1 or unknown or "out" not in opts:
        print(_USAGE + (f"\nunknown options: {sorted(unknown)}" if unknown else ""), file=sys.stderr)
        return 2
    root = Path(positional[0])
    if not (root / "meta" / "info.json").exists():
        print(f"error: {root} is not a LeRobot dataset (no meta/info.json)", file=sys.stderr)
        return 2
    total = json.loads((root / "meta" / "info.json").read_text())["total_episodes"]
    episode = int(opts.get("episode", 0))
    if not 0 <= episode < total:
        print(f"error: episode must be in [0, {total}), got {episode}", file=sys.stderr)
        return 2
    out = Path(opts["out"])
    out.parent.mkdir(parents=True, exist_ok=True)
    ep = load_episode(root, episode)
    png = out if out.suffix == ".png" else out.with_suffix(".png")
    contact_sheet(ep, episode_meta(root, episode), png, int(opts.get("columns", 8)))
    video = png.with_suffix(".mp4")
    write_video(ep, video)
    print(f"wrote {png} and {video} ({len(ep['time'])} frames)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
