"""Open a USIM LeRobot dataset for a policy: split by ``meta/split.json``, chunk delta timestamps, a
feature check that names what is missing, and a sampler whose order depends only on (seed, epoch) so a
resumed run sees the same batches."""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Sampler

SPLIT_FILE = "meta/split.json"
EPISODES_FILE = "meta/usim_episodes.jsonl"


class EmptySplitError(ValueError):
    """A split named in meta/split.json has no episodes (tiny collections round 23 % of 2 down to 0)."""


class DatasetError(ValueError):
    """A dataset that cannot be trained on as it is; the message names the file, column or episode."""


def check_dataset_root(root: str | Path) -> Path:
    root = Path(root)
    if not (root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"{root} is not a LeRobot dataset (no meta/info.json)")
    return root


def check_data_files(root: str | Path, meta) -> None:
    """Every data/video file the metadata names exists, every parquet file reads, and the numeric columns
    hold only finite values (a NaN action would otherwise surface as a NaN loss many steps later)."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    root = Path(root)
    episodes = meta.episodes
    numeric = [k for k, f in meta.features.items() if f["dtype"] in ("float32", "float64")]
    numeric = [k for k in numeric if k not in ("timestamp",)]
    data_files = sorted(
        {(int(c), int(f)) for c, f in zip(episodes["data/chunk_index"], episodes["data/file_index"])}
    )
    for key in meta.video_keys:
        pairs = zip(episodes[f"videos/{key}/chunk_index"], episodes[f"videos/{key}/file_index"])
        for c, f in sorted({(int(c), int(f)) for c, f in pairs}):
            path = root / meta.video_path.format(video_key=key, chunk_index=c, file_index=f)
            if not path.is_file() or path.stat().st_size == 0:
                raise DatasetError(f"video file {path} is missing or empty (feature {key!r})")
    for c, f in data_files:
        path = root / meta.data_path.format(chunk_index=c, file_index=f)
        if not path.is_file():
            raise DatasetError(f"data file {path} is missing")
        try:
            table = pq.read_table(path, columns=[*numeric, "episode_index", "frame_index"])
        except Exception as err:  # noqa: BLE001 - pyarrow raises several types for a broken file
            raise DatasetError(
                f"data file {path} is corrupt or truncated ({type(err).__name__}: {err})"
            ) from None
        for key in numeric:
            col = table.column(key).combine_chunks()
            if pa.types.is_list(col.type) or pa.types.is_fixed_size_list(col.type):
                col = col.flatten()
            values = col.to_numpy(zero_copy_only=False).astype(np.float64).reshape(table.num_rows, -1)
            bad = ~np.isfinite(values).all(axis=1)
            if bad.any():
                row = int(np.flatnonzero(bad)[0])
                ep = table.column("episode_index")[row].as_py()
                frame = table.column("frame_index")[row].as_py()
                raise DatasetError(
                    f"{key!r} holds non-finite values in {int(bad.sum())} frame(s) of {path.name} (first: "
                    f"episode {ep}, frame {frame}); fix or drop those episodes"
                )


def read_split(root: str | Path, split: str) -> list[int]:
    """Episode indices of ``split`` from ``meta/split.json``."""
    path = Path(root) / SPLIT_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: the dataset needs a train/test split file")
    splits = json.loads(path.read_text())
    if split not in splits:
        raise KeyError(f"split {split!r} not in {path}; it has {sorted(splits)}")
    return sorted(int(i) for i in splits[split])


def read_episode_meta(root: str | Path) -> dict[int, dict]:
    """``meta/usim_episodes.jsonl`` as {episode_index: record} (empty when the file is absent)."""
    path = Path(root) / EPISODES_FILE
    if not path.is_file():
        return {}
    records = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return {int(r["episode_index"]): r for r in records}


def check_features(available: Sequence[str], required: Sequence[str], root: str | Path) -> None:
    missing = [k for k in required if k not in available]
    if missing:
        raise KeyError(
            f"dataset {root} lacks feature(s) {missing} that the recipe needs; it has {sorted(available)}"
        )


def open_dataset(
    root: str | Path,
    policy,
    split: str | None = "train",
    video_backend: str = "pyav",
    repo_id: str = "usim",
    episodes: Sequence[int] | None = None,
):
    """LeRobotDataset of ``split`` with the policy's delta timestamps, after checking its features."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    root = check_dataset_root(root)
    try:
        meta = LeRobotDatasetMetadata(repo_id, root=root)
    except (OSError, ValueError, KeyError) as err:
        raise DatasetError(f"cannot read the metadata of {root} ({type(err).__name__}: {err})") from None
    check_features(list(meta.features), policy.dataset_features(), root)
    check_data_files(root, meta)
    if episodes is None and split is not None:
        episodes = read_split(root, split)
        if not episodes:
            raise EmptySplitError(f"split {split!r} of {root} holds no episodes (see {root / SPLIT_FILE})")
    return LeRobotDataset(
        repo_id,
        root=root,
        episodes=list(episodes) if episodes is not None else None,
        delta_timestamps=policy.delta_timestamps(meta.fps),
        video_backend=video_backend,
    )


def dataset_stats(root: str | Path, repo_id: str = "usim") -> dict:
    """``meta/stats.json`` as lerobot wrote it: over *every* episode, test split included. Normalisers
    take ``split_stats(root, "train")`` instead, so nothing fitted sees the test split."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    root = check_dataset_root(root)
    try:
        stats = LeRobotDatasetMetadata(repo_id, root=root).stats
    except (OSError, ValueError, KeyError) as err:
        raise DatasetError(f"cannot read the metadata of {root} ({type(err).__name__}: {err})") from None
    if not stats:
        raise DatasetError(f"{root}/meta/stats.json is missing or empty: the normaliser needs it")
    check_stats_finite(stats, f"{root}/meta/stats.json")
    return stats


def check_stats_finite(stats: dict, where: str) -> None:
    """NaN/Inf in a statistic means NaN/Inf in the data: say which feature before anything is fitted."""
    for key, entry in stats.items():
        for name in ("mean", "std", "min", "max"):
            value = entry.get(name) if isinstance(entry, dict) else None
            if value is None:
                continue
            arr = _as_array(value)
            if arr.dtype.kind in "fiub" and not np.isfinite(arr).all():
                raise DatasetError(
                    f"{where}: {key!r} has a non-finite {name}: the data holds NaN/Inf; "
                    "fix or drop those episodes"
                )


def _as_array(value) -> np.ndarray:
    """A parquet stat cell as a float array; image stats come back as nested object arrays (C, 1, 1)."""
    arr = np.asarray(value)
    if arr.dtype == object:
        arr = np.asarray(arr.tolist(), dtype=np.float64)
    return arr.astype(np.float64) if arr.dtype.kind in "fiub" else arr


def split_stats(root: str | Path, split: str = "train") -> dict:
    """Normalisation statistics of one split: lerobot's per-episode stats (``meta/episodes``) of the
    split's episodes, pooled with lerobot's ``aggregate_stats`` -- the same pooling that produced
    ``stats.json`` from all episodes (exact min/max/mean/std; quantiles count-weighted as lerobot does)."""
    from lerobot.datasets.compute_stats import aggregate_stats
    from lerobot.datasets.io_utils import load_nested_dataset
    from lerobot.datasets.utils import EPISODES_DIR

    root = check_dataset_root(root)
    episodes = read_split(root, split)
    if not episodes:
        raise EmptySplitError(f"split {split!r} of {root} holds no episodes (see {root / SPLIT_FILE})")
    table = load_nested_dataset(root / EPISODES_DIR, episodes=episodes)
    columns = [c for c in table.column_names if c.startswith("stats/")]
    if not columns:
        raise KeyError(f"{root / EPISODES_DIR} has no per-episode stats columns (stats/<feature>/<stat>)")
    found = sorted(int(i) for i in table["episode_index"])
    if found != episodes:
        missing = sorted(set(episodes) - set(found))
        raise KeyError(f"split {split!r} names episode(s) {missing[:10]} absent from {root / EPISODES_DIR}")
    per_episode = []
    for row in table.select_columns(columns):
        ep: dict[str, dict[str, np.ndarray]] = {}
        for col, value in row.items():
            _, feature, stat = col.split("/", 2)
            if value is not None:
                ep.setdefault(feature, {})[stat] = _as_array(value)
        per_episode.append(ep)
    stats = aggregate_stats(per_episode)
    check_stats_finite(stats, f"the {split!r} split's per-episode stats in {root / EPISODES_DIR}")
    return stats


class EpochShuffleSampler(Sampler[int]):
    """A fresh permutation per epoch drawn from ``(seed, epoch)`` only -- reproducible after a resume."""

    def __init__(self, size: int, seed: int = 0):
        self.size, self.seed, self.epoch = size, seed, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __iter__(self) -> Iterator[int]:
        g = torch.Generator().manual_seed(self.seed * 100_003 + self.epoch)
        return iter(torch.randperm(self.size, generator=g).tolist())

    def __len__(self) -> int:
        return self.size


class BalancedEpochSampler(EpochShuffleSampler):
    """``size`` draws per epoch, with replacement, frame ``i`` with probability ``weights[i]``; like the
    uniform sampler, the draw depends only on ``(seed, epoch)``, so a resumed run sees the same batches."""

    def __init__(self, weights: np.ndarray, seed: int = 0):
        super().__init__(len(weights), seed)
        self.weights = torch.as_tensor(np.asarray(weights, dtype=np.float64))

    def __iter__(self) -> Iterator[int]:
        g = torch.Generator().manual_seed(self.seed * 100_003 + self.epoch)
        return iter(torch.multinomial(self.weights, self.size, replacement=True, generator=g).tolist())


def balance_weights(
    groups: Sequence, power: float = 1.0, group_weights: dict[str, float] | None = None
) -> np.ndarray:
    """Per-frame sampling probabilities that give each group a mass proportional to ``frames ** (1 -
    power)``: ``power=1`` samples every group equally often, ``power=0`` every frame (the uniform sampler),
    in between the temperature sampling of multi-task training. ``group_weights`` then multiplies a
    group's mass (``{"navigation": 2}`` draws navigation twice as often as a group of weight 1). Frames
    within a group stay uniform."""
    if not 0.0 <= power <= 1.0:
        raise ValueError(f"data.balance_power must be in [0, 1], got {power}")
    names, inverse, counts = np.unique(np.asarray(groups, dtype=str), return_inverse=True, return_counts=True)
    factor = np.ones(len(names))
    for name, weight in (group_weights or {}).items():
        if str(name) not in names or not float(weight) > 0:
            raise ValueError(
                f"data.group_weights: {name!r}={weight} needs a group of the data and a weight > 0; "
                f"the groups are {names.tolist()}"
            )
        factor[names.tolist().index(str(name))] = float(weight)
    w = counts[inverse].astype(np.float64) ** -power * factor[inverse]
    return w / w.sum()


def frame_groups(dataset, root: str | Path, key: str) -> list[str]:
    """The ``key`` of each frame's episode record in ``meta/usim_episodes.jsonl`` (``task_id``,
    ``category``, ``scene`` ...), in the dataset's index order."""
    records = read_episode_meta(root)
    if not records:
        raise DatasetError(f"data.balance_by={key!r} needs {Path(root) / EPISODES_FILE}, which is absent")
    episodes = dataset.hf_dataset.select_columns(["episode_index"]).with_format("numpy")["episode_index"]
    by_episode = {}
    for ep in np.unique(episodes).tolist():
        record = records.get(int(ep))
        if record is None or key not in record:
            raise DatasetError(
                f"data.balance_by={key!r}: episode {ep} has no such field in {Path(root) / EPISODES_FILE}; "
                f"its records have {sorted({k for r in records.values() for k in r})}"
            )
        by_episode[int(ep)] = str(record[key])
    return [by_episode[int(ep)] for ep in episodes]


class CachedDataset(torch.utils.data.Dataset):
    """Memoises decoded items (``data.cache_items=true``): for small datasets that are read many times
    (tests, overfitting checks), decode each frame once instead of every epoch."""

    def __init__(self, dataset):
        self.dataset = dataset
        self.meta = getattr(dataset, "meta", None)
        self._cache: dict[int, dict] = {}

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, index: int) -> dict:
        item = self._cache.get(index)
        if item is None:
            item = self._cache[index] = self.dataset[index]
        return item
