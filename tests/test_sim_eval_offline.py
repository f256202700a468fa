"""Offline APE through u0.ape against labels computed independently, padding included; CAP error."""

import numpy as np
import pytest
import torch

from sim_eval.offline import evaluate_offline, offline_table


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    from u0.testing import write_synthetic_dataset

    root = tmp_path_factory.mktemp("synth") / "ds"
    write_synthetic_dataset(root, num_episodes=4, episode_length=12, image_size=16, test_episodes=(2, 3))
    return root


class _Fixed:
    """Wraps a tiny U0 but predicts a fixed normalised chunk (zeros) or the label itself (oracle)."""

    def __init__(self, inner, oracle: bool):
        self.inner, self.oracle = inner, oracle
        self.normalizer, self.action_key = inner.normalizer, inner.action_key
        self.training = False

    def delta_timestamps(self, fps):
        return self.inner.delta_timestamps(fps)

    def dataset_features(self):
        return self.inner.dataset_features()

    def eval(self):
        return self

    def train(self, mode=True):
        return self

    def sample_actions(self, batch, generator=None):
        label = self.normalizer.normalize("action", batch["action"].float())
        return label if self.oracle else torch.zeros_like(label)


def test_offline_ape_matches_independent_labels(synth, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from sim_eval.testing import tiny_u0_checkpoint
    from u0.testing import make_episode

    stats = LeRobotDataset("usim/ds", root=synth).meta.stats
    tiny = tiny_u0_checkpoint(tmp_path / "ck", stats)
    assert evaluate_offline(_Fixed(tiny, oracle=True), synth)["overall"]["ape"] == pytest.approx(
        0.0, abs=1e-10
    )
    res = evaluate_offline(_Fixed(tiny, oracle=False), synth, batch_size=5)
    # expected: the policy predicts its normalised zero = the centre of the (all-split) stats it was built
    # with; APE scores it and the labels of the test episodes (2, 3) min-max normalised with the *train*
    # episodes' (0, 1) range, taken from the raw episodes, chunk t..t+15
    lo, hi = np.asarray(stats["action"]["min"]), np.asarray(stats["action"]["max"])
    train = np.concatenate([make_episode(e, 12, 16).action for e in (0, 1)])
    tlo, thi = train.min(0), train.max(0)
    tscale = np.where((thi - tlo) / 2 < 1e-6, 1, (thi - tlo) / 2)
    pred = ((hi + lo) / 2 - (thi + tlo) / 2) / tscale
    per_cat, first_cat = {}, {}
    for e in (2, 3):
        ep = make_episode(e, 12, 16)
        a = (ep.action - (thi + tlo) / 2) / tscale
        frames = [np.mean((a[t : t + 16] - pred) ** 2) for t in range(12)]  # steps past the end are masked
        per_cat.setdefault(ep.category, []).extend(frames)
        first_cat.setdefault(ep.category, []).extend(np.mean((a - pred) ** 2, axis=1))
    for cat, vals in per_cat.items():
        assert res["by_category"][cat]["ape"] == pytest.approx(np.mean(vals), rel=1e-4)
        assert res["by_category"][cat]["ape_first_action"] == pytest.approx(np.mean(first_cat[cat]), rel=1e-4)
        assert res["by_category"][cat]["frames"] == 12
    assert res["overall"]["ape"] == pytest.approx(np.mean(sum(per_cat.values(), [])), rel=1e-4)
    assert res["horizon"] == 16
    assert res["frames"] == 24 and not res["has_cap"]
    # the real tiny U0 with its CAP head runs end to end and reports the CAP error
    real = evaluate_offline(tiny, synth, max_frames=6)
    assert real["frames"] == 6 and real["has_cap"] and real["overall"]["cap_pos_err_m"] > 0
    table = offline_table([("tiny", real)])
    assert "| Model | Navigation | Grasping | Transport | Tracking | Overall |" in table
    assert "First-action APE" in table and "| tiny (16) |" in table


def test_split_stats_come_from_the_train_episodes_only(synth):
    """Checked against the raw episodes (u0.testing.make_episode), not against lerobot's own numbers."""
    from u0.testing import make_episode
    from u0.training.data import dataset_stats, split_stats

    train = split_stats(synth, "train")
    for key, attr in (("action", "action"), ("observation.state", "state")):
        raw = np.concatenate([getattr(make_episode(e, 12, 16), attr) for e in (0, 1)]).astype(np.float64)
        np.testing.assert_allclose(train[key]["min"], raw.min(0), atol=1e-6)
        np.testing.assert_allclose(train[key]["max"], raw.max(0), atol=1e-6)
        np.testing.assert_allclose(train[key]["mean"], raw.mean(0), atol=1e-5)
        np.testing.assert_allclose(train[key]["std"], raw.std(0), atol=1e-5)
        assert int(np.asarray(train[key]["count"]).item()) == 24
    full = dataset_stats(synth)  # stats.json spans the test episodes too: the two differ
    assert not np.allclose(full["observation.state"]["max"], train["observation.state"]["max"])


def test_frame_cache_gives_the_decoders_numbers(tmp_path):
    """The cached path changes speed only: the real tiny U0's APE and CAP error are the same numbers as with
    video decoding; ``auto`` decodes until a cache exists and then reads it."""
    import shutil

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from sim_eval.offline import use_frame_cache
    from sim_eval.testing import tiny_u0_checkpoint
    from u0.testing import write_synthetic_dataset
    from u0.training.frame_cache import CACHE_DIR

    root = tmp_path / "ds"
    write_synthetic_dataset(root, num_episodes=4, episode_length=12, image_size=16, test_episodes=(2, 3))
    tiny = tiny_u0_checkpoint(tmp_path / "ck", LeRobotDataset("usim/ds", root=root).meta.stats)
    decoded = evaluate_offline(tiny, root, max_frames=10, frame_cache="auto")
    assert not decoded.pop("frame_cache") and not (root / CACHE_DIR).exists()
    built = evaluate_offline(tiny, root, max_frames=10, frame_cache="true")
    assert built.pop("frame_cache") and (root / CACHE_DIR).is_dir()
    reused = evaluate_offline(tiny, root, max_frames=10, frame_cache="auto")
    assert reused.pop("frame_cache")
    for res in (decoded, built, reused):
        res.pop("wall_s")
    assert built == decoded and reused == decoded and decoded["has_cap"]
    for npy in (root / CACHE_DIR).glob("*.npy"):  # blank the cached frames: the cached path must read them
        frames = np.load(npy, mmap_mode="r+")
        frames[:] = 0
        frames.flush()
    blanked = evaluate_offline(tiny, root, max_frames=10, frame_cache="auto")
    assert blanked["overall"]["ape"] != decoded["overall"]["ape"]
    assert not evaluate_offline(tiny, root, max_frames=2, frame_cache="false")["frame_cache"]
    with pytest.raises(Exception, match="frame_cache='maybe' is unknown; valid: auto, true, false"):
        use_frame_cache(root, "maybe")
    shutil.rmtree(root / CACHE_DIR)
