"""Decoded-frame cache (``data.frame_cache=true``): every camera's frames decoded once into a uint8
memory-mapped array, read back instead of decoding video for every training sample.

Why: on 2 CPU cores, h264 decoding of two cameras costs as much as the forward/backward pass of a tiny
policy (benchmarks/bench_train_data.py); a dataset is read many epochs, but decoding the same frames again
each epoch buys nothing. The cache lives in the dataset folder (``.frame_cache/<camera>.npy``, one
``(total_frames, H, W, 3)`` array per camera, indexed by the dataset's global frame index), is built once
and reused by every run on that dataset, and is rebuilt when the dataset's videos change (fingerprint of
``meta/info.json`` and the video files). Memory-mapped, so DataLoader workers share the page cache
instead of each holding a copy; uint8, so it is 4x smaller than float frames (a per-item cache).

Only the video lookup changes: lerobot's reader still computes the query timestamps (delta timestamps,
episode-boundary clamping, padding flags) and applies image transforms; the cache maps each timestamp to
``round(ts * fps)`` within the episode, as the decoder's nearest-frame match does.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import torch

CACHE_DIR = ".frame_cache"
INDEX = "index.json"


def _fingerprint(root: Path, video_keys: list[str]) -> str:
    h = hashlib.sha256((root / "meta" / "info.json").read_bytes())
    for key in video_keys:
        for f in sorted((root / "videos" / key).rglob("*.mp4")):
            st = f.stat()
            h.update(f"{f.relative_to(root)}:{st.st_size}:{int(st.st_mtime)}".encode())
    return h.hexdigest()[:16]


def _decode_file(path: Path) -> list[np.ndarray]:
    """Every frame of one mp4, in presentation order, as HxWx3 uint8."""
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        stream.thread_type = "AUTO"
        frames = [(f.pts, f.to_ndarray(format="rgb24")) for f in container.decode(stream)]
    frames.sort(key=lambda x: x[0])
    return [f for _, f in frames]


def build_frame_cache(meta, root: str | Path, log=print) -> Path:
    """Decode every camera of the dataset at ``root`` into ``root/.frame_cache`` (no-op when current)."""
    root = Path(root)
    cache = root / CACHE_DIR
    keys = list(meta.video_keys)
    fp = _fingerprint(root, keys)
    index_file = cache / INDEX
    if index_file.is_file() and json.loads(index_file.read_text()).get("fingerprint") == fp:
        return cache
    cache.mkdir(exist_ok=True)
    total = int(meta.total_frames)
    fps = float(meta.fps)
    shapes = {}
    for key in keys:
        h, w = meta.features[key]["shape"][:2]
        tmp = cache / f".{key}.npy.tmp"
        arr = np.lib.format.open_memmap(tmp, mode="w+", dtype=np.uint8, shape=(total, h, w, 3))
        decoded: dict[Path, list[np.ndarray]] = {}
        for ep in range(meta.total_episodes):
            rec = meta.episodes[ep]
            path = root / meta.get_video_file_path(ep, key)
            if path not in decoded:
                decoded.clear()  # files are visited in order: keep only the current one in memory
                decoded[path] = _decode_file(path)
            frames = decoded[path]
            start = int(round(float(rec[f"videos/{key}/from_timestamp"]) * fps))
            lo, hi = int(rec["dataset_from_index"]), int(rec["dataset_to_index"])
            n = hi - lo
            if start + n > len(frames):
                raise ValueError(
                    f"{path}: episode {ep} needs frames {start}..{start + n}, file has {len(frames)}"
                )
            arr[lo:hi] = np.stack(frames[start : start + n])
        arr.flush()
        del arr
        os.replace(tmp, cache / f"{key}.npy")
        shapes[key] = [total, h, w, 3]
        log(f"frame cache: {key} {total} frames {h}x{w} -> {cache / (key + '.npy')}")
    index_file.write_text(json.dumps({"fingerprint": fp, "fps": fps, "shapes": shapes}, indent=2))
    return cache


class CachedVideoQuery:
    """Stands in for ``DatasetReader._query_videos``: frames from the memmaps, same dtype and layout."""

    def __init__(self, cache: Path, meta, return_uint8: bool):
        self.cache = Path(cache)
        self.fps = float(meta.fps)
        self.keys = list(meta.video_keys)
        self.bounds = {
            ep: (int(meta.episodes[ep]["dataset_from_index"]), int(meta.episodes[ep]["dataset_to_index"]))
            for ep in range(meta.total_episodes)
        }
        self.return_uint8 = return_uint8
        self._arrays: dict[str, np.ndarray] | None = None

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_arrays"] = None  # reopened (memory-mapped) in each worker process
        return state

    def _open(self) -> dict[str, np.ndarray]:
        if self._arrays is None:
            self._arrays = {k: np.load(self.cache / f"{k}.npy", mmap_mode="r") for k in self.keys}
        return self._arrays

    def __call__(self, query_timestamps: dict[str, list[float]], ep_idx: int) -> dict[str, torch.Tensor]:
        arrays = self._open()
        lo, hi = self.bounds[ep_idx]
        out = {}
        for key, stamps in query_timestamps.items():
            idx = [min(hi - 1, lo + max(0, int(round(ts * self.fps)))) for ts in stamps]
            frames = torch.from_numpy(np.ascontiguousarray(arrays[key][idx])).permute(0, 3, 1, 2)
            if not self.return_uint8:
                frames = frames.float().div_(255.0)
            out[key] = frames.squeeze(0)
        return out


def _column(hf_dataset, key: str) -> np.ndarray:
    """One fixed-length list column as an (rows, dim) array, straight from Arrow: seconds for 341K rows,
    where stacking the datasets ``Column`` row by row takes minutes."""
    if getattr(hf_dataset, "_indices", None) is not None:  # a selected view: rows are not the table's
        return np.stack(hf_dataset.with_format("numpy")[key])
    col = hf_dataset.data.column(key).combine_chunks()
    return col.flatten().to_numpy(zero_copy_only=False).reshape(len(col), -1)


class CachedColumnQuery:
    """Stands in for ``DatasetReader._query_hf_dataset``: the delta-indexed columns (the action chunk) from
    numpy copies made once, instead of one Arrow query per key per sample.

    Why: with the frames cached, that query (~2-5 ms a sample: Arrow slicing, a features deep-copy, a
    tensor per row) was the data path's largest cost, a third of a word-tokenized u0_tiny step. Same
    values, dtypes and index clamping as lerobot's (the clamped absolute indices come in; the
    episode-filtered dataset's relative rows are looked up as lerobot does).
    """

    def __init__(self, reader, keys):
        self.columns = {k: _column(reader.hf_dataset, k) for k in keys}
        mapping = reader._absolute_to_relative_idx
        if mapping is None:
            self.rel = None
        else:
            self.rel = np.full(max(mapping) + 1, -1, dtype=np.int64)
            self.rel[list(mapping)] = list(mapping.values())

    def __call__(self, query_indices: dict[str, list[int]]) -> dict[str, torch.Tensor]:
        out = {}
        for key, q_idx in query_indices.items():
            if key not in self.columns:
                continue  # video keys: the frame query reads them
            rows = np.asarray(q_idx) if self.rel is None else self.rel[q_idx]
            out[key] = torch.from_numpy(self.columns[key][rows])
        return out


def attach_frame_cache(dataset, log=print):
    """Build (once) and plug the frame cache into a ``LeRobotDataset``, and read its delta-indexed columns
    from memory (:class:`CachedColumnQuery`); returns the dataset."""
    meta = dataset.meta
    if not meta.video_keys:
        return dataset
    cache = build_frame_cache(meta, dataset.root, log=log)
    reader = dataset._ensure_reader()
    if reader.delta_indices:
        keys = [k for k in reader.delta_indices if k not in meta.video_keys]
        reader._query_hf_dataset = CachedColumnQuery(reader, keys)
    reader._query_videos = CachedVideoQuery(cache, meta, bool(getattr(reader, "_return_uint8", False)))
    return dataset
