"""U0Policy: construction from recipes, checkpoint round trip, chunk queue, CAP output, model size."""

import json

import numpy as np
import pytest
import torch

from u0 import U0Policy, load_policy
from u0.testing import policy_config, synthetic_observation

STATS = {
    "observation.state": {"min": np.full(29, -1.0), "max": np.full(29, 1.0)},
    "action": {"min": np.full(13, -1.0), "max": np.full(13, 1.0)},
    "observation.target_pose": {
        "min": np.array([-1, -2, -1, -3, -3, -3.0]),
        "max": np.array([3, 2, 1, 3, 3, 3.0]),
    },
}


def _tiny(recipe="u0_tiny", overrides=()):
    cfg = policy_config(recipe, overrides)
    cfg.pop("kind")
    torch.manual_seed(0)
    return U0Policy.from_dataset_stats(cfg, STATS)


@pytest.fixture(scope="module")
def tiny():
    return _tiny()


def test_predict_chunk_shape_and_target(tiny):
    obs = synthetic_observation(0, 3)
    chunk = tiny.predict_action_chunk(obs, seed=0)
    assert chunk.shape == (16, 13) and chunk.dtype == np.float32
    out = tiny.predict(obs, seed=0)
    assert np.allclose(out["actions"], chunk)
    assert out["target_pose"].shape == (6,)
    assert tiny.control_mode == "chunk" and tiny.chunk_size == 16


def test_stereo_naming_is_the_same_slots(tiny):
    arm = synthetic_observation(1, 2)
    stereo = synthetic_observation(1, 2, stereo=True)
    assert np.allclose(tiny.predict_action_chunk(arm, seed=3), tiny.predict_action_chunk(stereo, seed=3))


def test_select_action_plays_out_the_chunk_queue(tiny, monkeypatch):
    calls = []
    real = tiny.predict_action_chunk

    def counting(obs, seed=None):
        calls.append(1)
        return real(obs, seed=len(calls))

    monkeypatch.setattr(tiny, "predict_action_chunk", counting)
    obs = synthetic_observation(0, 0)
    tiny.reset()
    first = [tiny.select_action(obs) for _ in range(16)]
    assert len(calls) == 1 and first[0].shape == (13,)
    tiny.select_action(obs)
    assert len(calls) == 2
    tiny.reset()
    tiny.select_action(obs)
    assert len(calls) == 3


def test_save_load_identical_actions(tmp_path, tiny):
    path = tiny.save_pretrained(tmp_path / "ckpt", recipe={"name": "test"})
    files = sorted(p.name for p in path.iterdir())
    assert files == ["config.json", "model.safetensors", "normalizer.safetensors"]
    meta = json.loads((path / "config.json").read_text())
    assert meta["policy"] == "u0" and meta["recipe"] == {"name": "test"}
    obs = synthetic_observation(2, 5)
    for loader in (U0Policy.from_pretrained, load_policy):
        back = loader(path)
        assert isinstance(back, U0Policy)
        assert np.array_equal(back.predict_action_chunk(obs, seed=7), tiny.predict_action_chunk(obs, seed=7))
    assert not np.array_equal(tiny.predict_action_chunk(obs, seed=7), tiny.predict_action_chunk(obs, seed=8))
    # saving again over an existing folder replaces it atomically (no temp folders left)
    tiny.save_pretrained(path)
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt"]


def test_no_cap_has_no_cap_parameters_or_loss():
    p = _tiny("u0_tiny_no_cap")
    assert p.cap is None
    assert not any("cap" in name for name, _ in p.named_parameters())
    assert p.predict(synthetic_observation(0, 0))["target_pose"] is None
    assert "observation.target_pose" not in p.dataset_features()


def test_smolvlm_backbone_plugs_in_by_recipe_override():
    # The tiny SmolVLM's LM has the byte vocabulary: u0_tiny's word tokenizer does not fit it, and says so.
    with pytest.raises(ValueError, match="needs 4355 ids but the LM vocab is 259.*tokenizer: byte"):
        _tiny(overrides=["policy.backbone={name: smolvlm_tiny}"])
    p = _tiny(overrides=["policy.backbone={name: smolvlm_tiny, tokenizer: byte}"])
    assert type(p.backbone).__name__ == "HFVLMBackbone"
    assert p.predict_action_chunk(synthetic_observation(0, 0), seed=0).shape == (16, 13)


def test_unknown_backbone_in_recipe_lists_registered():
    with pytest.raises(KeyError, match="eagle2_5.*smolvlm_tiny.*tiny"):
        _tiny(overrides=["policy.backbone.name=resnet"])


def _count(module):
    return sum(p.numel() for p in module.parameters())


def test_u0_full_on_meta_device_size_and_breakdown():
    """The paper-size model, counted without allocating it; the breakdown is docs/u0.md's table."""
    cfg = policy_config("u0_full")
    cfg.pop("kind")
    from u0.policy import U0Config
    from u0.policy_base import config_from_dict
    from u0.sensors.normalizer import Normalizer

    conf = config_from_dict(U0Config, cfg)
    with torch.device("meta"):
        p = U0Policy(
            conf,
            Normalizer(
                conf.normalization, {"observation.state": 29, "action": 13, "observation.target_pose": 6}
            ),
        )
    bb, ae = p.backbone, p.action_expert
    # SigLIP so400m (no pooling head): 27 x (4 x 1152^2 attn + 2 x 1152 x 4304 mlp + norms) + embeddings
    assert len(bb.vision_model.encoder.layers) == 27
    assert bb.vision_model.config.hidden_size == 1152 and bb.tokens_per_image == 256  # 16x16, no shuffle
    assert len(bb.language_model.layers) == 12 and bb.hidden_size == 2048
    qwen_layer = 2048 * 2048 * 2 + 2048 * 1024 * 2 + 3 * 2048 * 6144 + 2 * 128 + 2 * 2048
    assert _count(bb.language_model) == 151680 * 2048 + 12 * qwen_layer + 2048
    assert _count(bb.mlp1) == 1152 * 2048 + 2048  # one Linear, as the release
    per_emb = 32 * ((32 * 1536 + 1536) + (3072 * 1536 + 1536) + (1536 * 1536 + 1536))
    assert _count(ae.action_encoder) == per_emb
    assert _count(p.state_encoder) == 32 * ((64 * 1024 + 1024) + (1024 * 1536 + 1536))
    assert _count(ae.action_decoder) == 32 * ((1024 * 1024 + 1024) + (1024 * 32 + 32))
    total = _count(p)
    # REFERENCE §3: the published "3B" counts more than the pieces; a faithful rebuild lands near 2.3-2.7B.
    assert 2.3e9 <= total <= 3.5e9, total
    parts = {
        "vision": _count(bb.vision_model),
        "connector": _count(bb.mlp1),
        "lm": _count(bb.language_model),
        "vl_attention": _count(ae.vl_self_attention) + _count(ae.vlln),
        "dit": _count(ae.model),
        "embodiment_mlps": _count(ae.action_encoder) + _count(ae.action_decoder) + _count(p.state_encoder),
        "tokens": _count(ae.future_tokens) + _count(ae.position_embedding),
        "cap": _count(p.cap),
    }
    assert sum(parts.values()) == total


def test_groot_checkpoint_folder_initialises_backbone_and_action_head(tmp_path, tiny):
    """A folder in GR00T N1.5's naming (written from a policy) loads back into every mapped weight --
    CAP included, as the authors' release stores it -- and a partial or extended folder raises."""
    from safetensors.torch import save_file

    from u0.groot_weights import export_groot_state
    from u0.weights import LayoutMismatchError

    folder = tmp_path / "groot"
    folder.mkdir()
    state = {k: v.contiguous() for k, v in export_groot_state(tiny).items()}
    assert any(k.startswith("backbone.eagle_model.language_model.model.layers.") for k in state)
    assert "action_head.model.timestep_encoder.timestep_embedder.linear_1.weight" in state
    save_file(state, str(folder / "model-00001-of-00001.safetensors"))
    fresh = _tiny(
        overrides=[
            f"policy.backbone.checkpoint={folder}",
            f"policy.action_head_checkpoint={folder}",
            "policy.backbone.tokenizer=words",
        ]
    )
    for name, value in tiny.state_dict().items():
        assert torch.equal(fresh.state_dict()[name], value), name
    broken = tmp_path / "broken"
    broken.mkdir()
    save_file({k: v for k, v in state.items() if "layers.1." not in k}, str(broken / "model.safetensors"))
    with pytest.raises(LayoutMismatchError, match=r"27 missing: vision_model\.encoder\.layers\.1\."):
        _tiny(overrides=[f"policy.backbone.checkpoint={broken}", "policy.backbone.tokenizer=words"])
    extra = tmp_path / "extra"
    extra.mkdir()
    save_file({**state, "action_head.new.weight": torch.zeros(2)}, str(extra / "model.safetensors"))
    with pytest.raises(LayoutMismatchError, match=r"1 unexpected: action_expert\.new\.weight"):
        _tiny(overrides=[f"policy.action_head_checkpoint={extra}", "policy.backbone.tokenizer=words"])


def test_hidden_state_dims_are_never_read_and_out_of_range_ones_refused():
    pwm = list(range(5, 13))
    policy = _tiny(overrides=[f"policy.hidden_state_dims={pwm}"]).eval()
    obs = synthetic_observation(0, 3)
    other = dict(obs, **{"observation.state": np.array(obs["observation.state"], dtype=np.float32).copy()})
    other["observation.state"][5:13] += 0.7  # the hidden dims change: nothing else does
    a, b = policy.predict_action_chunk(obs, seed=0), policy.predict_action_chunk(other, seed=0)
    np.testing.assert_array_equal(a, b)
    seen = _tiny(overrides=["policy.hidden_state_dims=[]"]).eval()  # without hiding, the change shows
    c, d = seen.predict_action_chunk(obs, seed=0), seen.predict_action_chunk(other, seed=0)
    assert not np.array_equal(c, d)
    with pytest.raises(ValueError, match=r"hidden_state_dims \[29\] outside the state's 0..28"):
        _tiny(overrides=["policy.hidden_state_dims=[29]"])


def test_vision_lr_scale_puts_exactly_the_vision_tower_in_its_own_group():
    from u0.training.loop import param_groups

    policy = _tiny()
    assert len(param_groups(policy, 3e-4)) == 1  # the default: the layout of earlier runs' optimiser state
    rest, vision = param_groups(policy, 3e-4, 10.0)
    tower = {id(p) for p in policy.backbone.vision_model.parameters()}
    assert {id(p) for p in vision["params"]} == tower and vision["lr"] == pytest.approx(3e-3)
    every = [id(p) for p in policy.parameters() if p.requires_grad]
    assert sorted(every) == sorted(id(p) for p in rest["params"] + vision["params"])
    with pytest.raises(ValueError, match="vision_lr_scale must be > 0"):
        param_groups(policy, 3e-4, 0.0)
