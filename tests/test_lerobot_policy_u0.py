"""lerobot_policy_u0: U0 as lerobot policy type ``u0`` (config from the recipes, processors, u0's model)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

pytest.importorskip("lerobot")

from lerobot.configs import FeatureType, PolicyFeature  # noqa: E402
from lerobot.configs.policies import PreTrainedConfig  # noqa: E402
from lerobot.policies.factory import get_policy_class, make_pre_post_processors  # noqa: E402

import lerobot_policy_u0  # noqa: E402
from lerobot_policy_u0 import U0Config  # noqa: E402
from u0 import U0Policy as OwnU0  # noqa: E402
from u0.testing import policy_config  # noqa: E402

H, S = 32, 29
INPUTS = {
    "observation.images.ego": PolicyFeature(FeatureType.VISUAL, (3, H, H)),
    "observation.images.wrist": PolicyFeature(FeatureType.VISUAL, (3, H, H)),
    "observation.state": PolicyFeature(FeatureType.STATE, (S,)),
    "observation.target_pose": PolicyFeature(FeatureType.STATE, (6,)),
}
OUTPUTS = {"action": PolicyFeature(FeatureType.ACTION, (13,))}
LO = np.linspace(-1.0, -0.2, 13)
LO[0] = 0.0  # a constant dimension, as USIM's arm joints are on stereo-only data
HI = np.linspace(0.3, 1.0, 13)
HI[0] = 0.0
STATS = {
    "action": {"min": LO, "max": HI},
    "observation.target_pose": {
        "min": np.array([-1, -2, -1, -3, -3, -3.0]),
        "max": np.array([3, 2, 1, 3, 3, 3.0]),
    },
    "observation.state": {"min": np.full(S, -5.0), "max": np.full(S, 5.0)},
}


def _config(**kw) -> U0Config:
    return U0Config(device="cpu", input_features=dict(INPUTS), output_features=dict(OUTPUTS), **kw)


def _batch(b=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    lo, hi = torch.tensor(LO, dtype=torch.float32), torch.tensor(HI, dtype=torch.float32)
    return {
        "observation.images.ego": torch.rand(b, 3, H, H, generator=g),
        "observation.images.wrist": torch.rand(b, 3, H, H, generator=g),
        "observation.state": torch.randn(b, S, generator=g),
        "observation.target_pose": torch.rand(b, 6, generator=g),
        "action": lo + (hi - lo) * torch.rand(b, 16, 13, generator=g),
        "action_is_pad": torch.zeros(b, 16, dtype=torch.bool),
        "task": ["Go to the charging station."] * b,
    }


def _stats_t():
    return {k: {s: torch.tensor(v, dtype=torch.float32) for s, v in d.items()} for k, d in STATS.items()}


def test_registered_with_lerobot_and_configured_from_the_recipe():
    assert PreTrainedConfig.get_choice_class("u0") is U0Config
    assert get_policy_class("u0").__module__ == "lerobot_policy_u0.modeling_u0"
    own = policy_config("u0_tiny")  # the same recipe through Hydra, as train.py composes it
    cfg = _config()
    for key in ("chunk_size", "n_action_steps", "backbone", "sensor_encoder", "action_expert", "head"):
        assert getattr(cfg, key) == own[key], key
    assert _config(chunk_size=8, n_action_steps=8).chunk_size == 8  # the command line wins
    with pytest.raises(ValueError, match="u0_tiny"):
        _config(recipe="nope")
    with pytest.raises(ValueError, match="observation.images.wrist"):
        get_policy_class("u0")(
            U0Config(
                device="cpu",
                input_features={k: v for k, v in INPUTS.items() if "wrist" not in k},
                output_features=dict(OUTPUTS),
            )
        )


def test_processors_sincos_state_and_min_max_action_and_target():
    cfg = _config()
    pre, post = make_pre_post_processors(cfg, dataset_stats=_stats_t())
    raw = _batch()
    out = pre(dict(raw))
    s = raw["observation.state"].clone()
    s[..., cfg.hidden_state_dims] = 0.0  # the recipe's hidden dims (pwm, velocities) are zeroed first
    assert cfg.hidden_state_dims == [5, 6, 7, 8, 9, 10, 11, 12, 18, 19, 20, 21, 22, 23]
    torch.testing.assert_close(out["observation.state"], torch.cat([torch.sin(s), torch.cos(s)], -1))
    lo, hi = torch.tensor(LO[1:], dtype=torch.float32), torch.tensor(HI[1:], dtype=torch.float32)
    torch.testing.assert_close(out["action"][..., 1:], 2 * (raw["action"][..., 1:] - lo) / (hi - lo) - 1)
    t_lo, t_hi = (
        torch.tensor(STATS["observation.target_pose"][k], dtype=torch.float32) for k in ("min", "max")
    )
    torch.testing.assert_close(
        out["observation.target_pose"], 2 * (raw["observation.target_pose"] - t_lo) / (t_hi - t_lo) - 1
    )
    torch.testing.assert_close(out["observation.images.ego"], raw["observation.images.ego"])  # not normalised
    back = post(out["action"][:, 0])
    torch.testing.assert_close(back[:, 1:], raw["action"][:, 0, 1:], atol=1e-5, rtol=1e-5)


def test_wraps_u0s_own_model_and_matches_it():
    """Same weights, same noise: the plugin's chunk equals u0's own U0Policy's on the same observation."""
    cfg = _config()
    torch.manual_seed(0)
    plugin = get_policy_class("u0")(cfg)
    own_cfg = policy_config("u0_tiny")
    own_cfg.pop("kind")
    own = OwnU0.from_dataset_stats(
        own_cfg, {k: {s: np.asarray(v) for s, v in d.items()} for k, d in STATS.items()}
    )
    assert isinstance(plugin.model, OwnU0)  # u0's class, not a copy
    missing = own.load_state_dict(plugin.model.state_dict(), strict=True)
    assert not missing.missing_keys
    pre, post = make_pre_post_processors(cfg, dataset_stats=_stats_t())
    raw = _batch(b=1)
    ours = plugin.predict_action_chunk(pre(dict(raw)), generator=torch.Generator().manual_seed(3))
    ours = post(ours[0]).numpy()
    own_batch = {
        k: v for k, v in raw.items() if k not in ("action", "action_is_pad", "observation.target_pose")
    }
    theirs = own.normalizer.unnormalize(
        "action", own.sample_actions(own_batch, generator=torch.Generator().manual_seed(3)).float()
    )[0].numpy()
    np.testing.assert_allclose(ours[:, 1:], theirs[:, 1:], atol=1e-4)  # dim 0 is constant: see processor_u0
    loss, logs = plugin.forward(pre(dict(_batch())))
    assert torch.isfinite(loss) and {"action_loss", "cap_loss"} <= set(logs)
    loss.backward()


def test_save_and_load_the_lerobot_way(tmp_path):
    cfg = _config()
    torch.manual_seed(0)
    policy = get_policy_class("u0")(cfg)
    pre, post = make_pre_post_processors(cfg, dataset_stats=_stats_t())
    for obj in (policy, pre, post):
        obj.save_pretrained(tmp_path)
    assert json.loads((tmp_path / "config.json").read_text())["type"] == "u0"
    loaded_cfg = PreTrainedConfig.from_pretrained(str(tmp_path))
    loaded_cfg.pretrained_path = tmp_path
    assert loaded_cfg.backbone == cfg.backbone and loaded_cfg.chunk_size == cfg.chunk_size
    loaded = get_policy_class("u0").from_pretrained(str(tmp_path), config=loaded_cfg)
    pre2, post2 = make_pre_post_processors(loaded_cfg, pretrained_path=str(tmp_path))
    obs = {k: v for k, v in _batch(b=1).items() if k not in ("action", "action_is_pad")}
    outs = []
    for p, a, b in ((policy, pre, post), (loaded, pre2, post2)):
        p.reset()
        torch.manual_seed(7)
        outs.append(b(p.select_action(a(dict(obs)))))
    torch.testing.assert_close(outs[0], outs[1])
    assert outs[0].shape == (1, 13)
    assert lerobot_policy_u0.SinCosStateStep in {type(s) for s in pre2.steps}
