"""The decoded-frame cache gives exactly the frames lerobot's video decoding gives, is built once per
dataset, is rebuilt when the videos change, and trains to the same losses as decoding."""

import json

import numpy as np
import torch

from u0.testing import compose_recipe, policy_config, write_synthetic_dataset
from u0.training.data import dataset_stats, open_dataset
from u0.training.frame_cache import CACHE_DIR, INDEX, attach_frame_cache
from u0.training.loop import build_policy, train


def _datasets(root):
    policy = build_policy(policy_config("u0_tiny"), dataset_stats(root))
    return open_dataset(root, policy, split=None), attach_frame_cache(open_dataset(root, policy, split=None))


def test_cached_items_equal_decoded_items_and_cache_is_reused(tmp_path):
    root = write_synthetic_dataset(tmp_path / "u", num_episodes=3, episode_length=12, image_size=24)
    decoded, cached = _datasets(root)
    keys = decoded.meta.video_keys
    assert len(keys) == 2
    for i in range(len(decoded)):  # every frame of every episode (several episodes share one mp4)
        a, b = decoded[i], cached[i]
        assert set(a) == set(b)
        for k in keys:
            assert a[k].dtype == b[k].dtype and torch.equal(a[k], b[k]), (i, k)
        assert torch.equal(a["action"], b["action"])
    cache = root / CACHE_DIR
    arrays = {k: np.load(cache / f"{k}.npy", mmap_mode="r") for k in keys}
    assert all(a.dtype == np.uint8 and a.shape == (36, 24, 24, 3) for a in arrays.values())
    stamp = (cache / f"{keys[0]}.npy").stat().st_mtime_ns
    _datasets(root)  # a second run reuses the cache
    assert (cache / f"{keys[0]}.npy").stat().st_mtime_ns == stamp
    index = json.loads((cache / INDEX).read_text())
    index["fingerprint"] = "stale"
    (cache / INDEX).write_text(json.dumps(index))
    _datasets(root)  # a changed dataset is decoded again
    assert (cache / f"{keys[0]}.npy").stat().st_mtime_ns != stamp


def test_cached_columns_equal_lerobots_query_on_an_episode_filtered_split(tmp_path):
    """The action chunk from the in-memory columns equals lerobot's Arrow query, padding flags included,
    when the split's episodes are not the dataset's first (relative rows differ from absolute ones)."""
    root = write_synthetic_dataset(
        tmp_path / "u", num_episodes=4, episode_length=10, image_size=16, test_episodes=(0, 2)
    )
    policy = build_policy(policy_config("u0_tiny"), dataset_stats(root))
    plain = open_dataset(root, policy, split="train")
    cached = attach_frame_cache(open_dataset(root, policy, split="train"))
    assert type(cached._ensure_reader()._query_hf_dataset).__name__ == "CachedColumnQuery"
    assert len(plain) == len(cached) == 20
    for i in range(len(plain)):
        a, b = plain[i], cached[i]
        assert set(a) == set(b)
        for k in ("action", "action_is_pad", "observation.state", "episode_index"):
            assert a[k].dtype == b[k].dtype and torch.equal(a[k], b[k]), (i, k)
    assert int(cached[0]["episode_index"]) == 1 and cached[9]["action_is_pad"].any()


def test_training_with_the_cache_matches_decoding(tmp_path):
    root = write_synthetic_dataset(tmp_path / "u", num_episodes=3, episode_length=12, image_size=24)
    torch.set_num_threads(1)
    losses = {}
    for cache in (False, True):
        run = tmp_path / f"run_{cache}"
        overrides = ["data.num_workers=0", "logger=none", "train.progress=false", "train.batch_size=4"]
        overrides += ["train.log_every=1", "train.steps=3", "eval.enabled=false", f"data.frame_cache={cache}"]
        train(compose_recipe("u0_tiny", [*overrides, f"data.root={root}", f"output_dir={run}"]))
        lines = (run / "metrics.jsonl").read_text().splitlines()
        losses[cache] = [json.loads(x)["loss"] for x in lines]
    assert losses[True] == losses[False]
