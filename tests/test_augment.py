"""Training-time image augmentation: random 95 % crop + colour jitter on the camera images only, seeded by
torch's generator (so a resumed run repeats it), off unless a recipe enables it; evaluation never sees it
(the policy's own preprocessing is untouched)."""

import pytest
import torch

from u0.testing import compose_recipe
from u0.training.augment import AugmentConfig, ImageAugment, make_augment


def _batch(n=3, size=40):
    g = torch.Generator().manual_seed(0)
    return {
        "observation.images.ego": torch.rand(n, 3, size, size, generator=g),
        "observation.images.wrist": torch.rand(n, 3, size, size, generator=g),
        "observation.state": torch.rand(n, 29, generator=g),
        "task": ["a"] * n,
    }


def test_crop_is_95_percent_of_each_side_and_a_window_of_the_image():
    aug = ImageAugment(AugmentConfig(enabled=True, brightness=0, contrast=0, saturation=0, hue=0))
    batch = _batch(size=40)
    torch.manual_seed(3)
    out = aug(batch)
    img = out["observation.images.ego"]
    assert img.shape == (3, 3, 38, 38)  # int(40 * 0.95)
    src = batch["observation.images.ego"][0]
    windows = [src[:, t : t + 38, s : s + 38] for t in range(3) for s in range(3)]
    assert any(torch.equal(img[0], w) for w in windows)  # no jitter: exactly a crop
    assert torch.equal(out["observation.state"], batch["observation.state"]) and out["task"] == batch["task"]


def test_jitter_changes_colours_within_range_and_is_seeded():
    aug = make_augment({"enabled": True})
    batch = _batch()
    torch.manual_seed(7)
    a = aug(batch)["observation.images.wrist"]
    torch.manual_seed(7)
    b = aug(batch)["observation.images.wrist"]
    torch.manual_seed(8)
    c = aug(batch)["observation.images.wrist"]
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert a.min() >= 0 and a.max() <= 1
    same = {"observation.images.ego": batch["observation.images.ego"][:1].expand(4, -1, -1, -1)}
    out = aug(same)["observation.images.ego"]
    assert not torch.equal(out[0], out[1])  # every sample (and camera) gets its own draw


def test_off_by_default_and_options_are_checked():
    assert make_augment(None) is None and make_augment({"enabled": False}) is None
    # the authors' recipe at paper scale; off at CPU scale, where it kept the vision tower from learning
    tiny = ["u0_tiny", "u0_tiny_no_cap", "groot_n15_tiny", "pi05_tiny", "openvla_tiny", "openvla_oft_tiny"]
    assert not any(compose_recipe(r).train.augment.enabled for r in tiny)
    assert compose_recipe("u0_full").train.augment.enabled
    assert compose_recipe("u0_full").train.augment.crop_scale == 0.95
    assert compose_recipe("openvla").train.augment.enabled and compose_recipe("pi05").train.augment.enabled
    with pytest.raises(KeyError, match="valid: brightness"):
        make_augment({"enabled": True, "crop": 0.9})
    with pytest.raises(ValueError, match="crop_scale"):
        make_augment({"enabled": True, "crop_scale": 1.5})
    with pytest.raises(ValueError, match="float"):
        make_augment({"enabled": True})(
            {"observation.images.ego": torch.zeros(1, 8, 8, 3, dtype=torch.uint8)}
        )
