"""A small, learnable synthetic USIM-format dataset for tests and benchmarks (no simulator needed).

It is written with lerobot's own API, with exactly the features ``usim.collect`` writes, so every test
exercises the real loading path (video decoding, delta timestamps, stats). Labels are deterministic
functions of what the policy sees -- the chunk from the state's phase and episode code, the CAP target
from the image colours -- so "overfit two episodes" tests are meaningful.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

STATE_DIM = 29
ACTION_DIM = 13
TARGET_DIM = 6
FPS = 10
CATEGORIES = ("grasping", "navigation", "transport", "tracking")
_TASKS = {
    "grasping": ("SynthGrasp", "pick up the blue block"),
    "navigation": ("SynthNavigate", "swim to the red buoy"),
    "transport": ("SynthTransport", "carry the box to the basket"),
    "tracking": ("SynthTrack", "follow the yellow fish"),
}


def usim_features(image_size: int) -> dict:
    """The USIM dataset's feature spec (ARCHITECTURE.md 'Dataset')."""
    video = {"dtype": "video", "shape": (image_size, image_size, 3), "names": ["height", "width", "channels"]}
    return {
        "observation.images.ego": dict(video),
        "observation.images.wrist": dict(video),
        "observation.state": {"dtype": "float32", "shape": (STATE_DIM,), "names": None},
        "action": {"dtype": "float32", "shape": (ACTION_DIM,), "names": None},
        "action_executed": {"dtype": "float32", "shape": (ACTION_DIM,), "names": None},
        "observation.target_pose": {"dtype": "float32", "shape": (TARGET_DIM,), "names": None},
    }


@dataclass(frozen=True)
class SyntheticEpisode:
    """One episode's frames as numpy arrays (what is written, so tests can compare against it)."""

    state: np.ndarray  # (T, 29)
    action: np.ndarray  # (T, 13)
    action_executed: np.ndarray  # (T, 13)
    target_pose: np.ndarray  # (T, 6)
    ego: np.ndarray  # (T, S, S, 3) uint8
    wrist: np.ndarray  # (T, S, S, 3) uint8
    task: str
    task_id: str
    category: str


def _episode_code(index: int) -> np.ndarray:
    return np.random.default_rng(1000 + index).uniform(-1.0, 1.0, size=3)


def synthetic_action(phase: np.ndarray, code: np.ndarray) -> np.ndarray:
    """Deterministic smooth label: (T,) phase in [0, 1] and the episode code -> (T, 13) in [-1, 1]."""
    j = np.arange(ACTION_DIM)
    freq = 0.25 + 0.05 * j  # under one period per episode: smooth, but no two dims alike
    offset = code[j % 3] * (1.0 + 0.2 * j)
    return (0.8 * np.sin(2 * math.pi * freq[None] * phase[:, None] + offset[None])).astype(np.float32)


def make_episode(index: int, length: int, image_size: int) -> SyntheticEpisode:
    """Episode ``index``: its code sets the images' colours, the chunk labels and the target pose."""
    code = _episode_code(index)
    category = CATEGORIES[index % len(CATEGORIES)]
    task_id, task = _TASKS[category]
    t = np.arange(length)
    phase = t / max(length - 1, 1)
    action = synthetic_action(phase, code)
    rng = np.random.default_rng(index)
    executed = np.clip(action + rng.normal(0.0, 0.05, action.shape).astype(np.float32), -1, 1)
    state = np.zeros((length, STATE_DIM), np.float32)
    state[:, 0] = phase  # a "joint" that reads the progress through the episode
    state[:, 1:4] = code
    state[:, 5:13] = np.vstack([np.zeros((1, 8)), executed[:-1, 5:13]])  # previous thruster command
    state[:, 13:] = 0.1 * np.sin(phase[:, None] * np.arange(1, STATE_DIM - 12)[None])
    target = np.zeros((length, TARGET_DIM), np.float32)
    target[:, 0] = 2.0 + code[0] - phase  # the target comes closer
    target[:, 1] = code[1]
    target[:, 2] = 0.5 * code[2]
    target[:, 5] = 0.3 * code[0] * (1 - phase)
    # Images: background colour from the code (so vision carries the target), a square moving with phase.
    base = ((code + 1.0) * 0.5 * 200 + 20).astype(np.uint8)
    ego = np.broadcast_to(base, (length, image_size, image_size, 3)).copy()
    wrist = np.broadcast_to(base[::-1], (length, image_size, image_size, 3)).copy()
    side = max(image_size // 4, 2)
    for k in range(length):
        x = int(phase[k] * (image_size - side))
        ego[k, side : 2 * side, x : x + side] = 255
        wrist[k, x : x + side, side : 2 * side] = 0
    return SyntheticEpisode(state, action, executed, target, ego, wrist, task, task_id, category)


def write_synthetic_dataset(
    root: str | os.PathLike,
    num_episodes: int = 4,
    episode_length: int = 24,
    image_size: int = 32,
    test_episodes: tuple[int, ...] | None = None,
    repo_id: str = "usim/synthetic",
    vcodec: str = "h264",
    drop_features: tuple[str, ...] = (),
) -> Path:
    """Write a synthetic USIM dataset at ``root`` (must not exist) and return the path.

    Files: lerobot v3 dataset + ``meta/split.json`` + ``meta/usim_episodes.jsonl`` + ``meta/modality.json``.
    ``test_episodes`` defaults to the last episode; ``drop_features`` leaves features out (to test the
    error a recipe gives on an incomplete dataset).
    """
    from lerobot.configs.video import RGBEncoderConfig
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = Path(root)
    ds = LeRobotDataset.create(
        repo_id=repo_id,
        fps=FPS,
        features={k: v for k, v in usim_features(image_size).items() if k not in drop_features},
        root=root,
        robot_type="bluerov2_heavy_alpha5",
        use_videos=True,
        rgb_encoder=RGBEncoderConfig(vcodec=vcodec, crf=18, g=2),
    )
    episodes_meta = []
    for index in range(num_episodes):
        ep = make_episode(index, episode_length, image_size)
        for k in range(episode_length):
            frame = {
                "observation.images.ego": ep.ego[k],
                "observation.images.wrist": ep.wrist[k],
                "observation.state": ep.state[k],
                "action": ep.action[k],
                "action_executed": ep.action_executed[k],
                "observation.target_pose": ep.target_pose[k],
                "task": ep.task,
            }
            ds.add_frame({k: v for k, v in frame.items() if k not in drop_features})
        ds.save_episode()
        episodes_meta.append(
            {
                "episode_index": index,
                "task_id": ep.task_id,
                "category": ep.category,
                "scene": "Synthetic",
                "seed": index,
                "duration_s": episode_length / FPS,
            }
        )
    ds.finalize()
    test = list(test_episodes) if test_episodes is not None else [num_episodes - 1]
    train = [i for i in range(num_episodes) if i not in test]
    for meta in episodes_meta:
        meta["split"] = "test" if meta["episode_index"] in test else "train"
    (root / "meta" / "split.json").write_text(json.dumps({"train": train, "test": test}))
    with open(root / "meta" / "usim_episodes.jsonl", "w") as f:
        for meta in episodes_meta:
            f.write(json.dumps(meta) + "\n")
    modality = {
        "state": {"joint_pos": {"start": 0, "end": 5}, "pwm": {"start": 5, "end": 13}},
        "action": {"joint_pos": {"start": 0, "end": 5}, "pwm": {"start": 5, "end": 13}},
        "video": {
            "ego": {"original_key": "observation.images.ego"},
            "wrist": {"original_key": "observation.images.wrist"},
        },
    }
    (root / "meta" / "modality.json").write_text(json.dumps(modality, indent=1))
    return root


RECIPES_DIR = Path(__file__).resolve().parents[1] / "recipes"

# train.py overrides for a few-step run on a synthetic dataset: no loader workers, items kept in memory,
# no logger or progress bar, a small batch, every step logged
FAST_TRAIN = (
    "data.num_workers=0",
    "data.cache_items=true",
    "logger=none",
    "train.progress=false",
    "train.batch_size=8",
    "train.log_every=1",
)


def compose_recipe(recipe: str, overrides: list[str] | tuple[str, ...] = ()):
    """The resolved Hydra config ``train.py recipe=<recipe> <overrides>`` would run (no app launched)."""
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(RECIPES_DIR), version_base=None):
        return compose("config", overrides=[f"recipe={recipe}", *overrides])


def policy_config(recipe: str = "u0_tiny", overrides: list[str] | tuple[str, ...] = ()) -> dict:
    """The recipe's ``policy`` section as a plain dict (``kind`` included)."""
    from omegaconf import OmegaConf

    return OmegaConf.to_container(compose_recipe(recipe, overrides).policy, resolve=True)


def synthetic_observation(index: int = 0, frame: int = 0, image_size: int = 32, stereo: bool = False) -> dict:
    """One unbatched env-style observation taken from synthetic episode ``index`` (DESIGN.md keys)."""
    ep = make_episode(index, max(frame + 1, 24), image_size)
    a, b = ("left", "right") if stereo else ("ego", "wrist")
    return {
        f"observation.images.{a}": ep.ego[frame],
        f"observation.images.{b}": ep.wrist[frame],
        "observation.state": ep.state[frame],
        "task": ep.task,
    }
