"""U0 parts: registry, normalisers, state transform, camera slots, CAP, flow-matching DiT."""

import numpy as np
import pytest
import torch

from u0 import registry
from u0.action.flow_dit import FlowDiTConfig, FlowMatchingActionExpert
from u0.heads.cap import CAPHead
from u0.processor import camera_slots, prepare_images, to_batch
from u0.sensors import Normalizer, pad_to, transform_state
from u0.tokenizer import ByteTokenizer


def test_registry_lists_builtin_parts():
    assert {"eagle2_5", "tiny", "smolvlm_tiny"} <= set(registry.available("backbone"))
    assert "category_mlp" in registry.available("sensor_encoder")
    assert "flow_dit" in registry.available("action_expert")
    assert "cap" in registry.available("head")
    assert "u0" in registry.available("policy")


@pytest.mark.parametrize("kind", ["backbone", "head", "action_expert", "sensor_encoder", "policy"])
def test_unknown_part_lists_registered(kind):
    with pytest.raises(KeyError) as err:
        registry.get(kind, "no_such_part")
    for name in registry.available(kind):
        assert name in str(err.value)


def test_unknown_part_option_lists_valid():
    with pytest.raises(TypeError, match="num_layers"):
        registry.build("action_expert", "flow_dit", num_layerz=3)


STATS = {
    "action": {
        "min": np.array([-2.0, 0.0, 5.0]),
        "max": np.array([2.0, 1.0, 5.0]),
        "mean": np.array([0.0, 0.5, 5.0]),
        "std": np.array([1.0, 0.25, 0.0]),
        "q01": np.array([-1.0, 0.1, 5.0]),
        "q99": np.array([1.0, 0.9, 5.0]),
    }
}


@pytest.mark.parametrize("mode", ["min_max", "mean_std", "q01_q99"])
def test_normalizer_roundtrip_and_save(tmp_path, mode):
    norm = Normalizer.from_stats({"action": mode}, STATS)
    x = torch.tensor([[0.5, 0.5, 5.0], [-0.9, 0.2, 5.0]])
    y = norm.normalize("action", x)
    assert torch.isfinite(y).all()
    assert torch.allclose(y[:, 2], torch.zeros(2))  # constant dim -> 0, never inf
    assert torch.allclose(norm.unnormalize("action", y), x, atol=1e-6)
    norm.save(tmp_path / "n.safetensors")
    back = Normalizer.load(tmp_path / "n.safetensors")
    assert back.modes == {"action": mode}
    assert torch.equal(back.normalize("action", x), y)


def test_min_max_maps_to_unit_interval_and_q99_clips():
    mm = Normalizer.from_stats({"action": "min_max"}, STATS)
    y = mm.normalize("action", torch.tensor([[-2.0, 0.0, 5.0], [2.0, 1.0, 5.0]]))
    assert torch.allclose(y[:, :2], torch.tensor([[-1.0, -1.0], [1.0, 1.0]]))
    q = Normalizer.from_stats({"action": "q01_q99"}, STATS)
    assert q.normalize("action", torch.tensor([[10.0, 0.5, 5.0]]))[0, 0] == 1.0


def test_normalizer_errors_name_the_problem():
    with pytest.raises(KeyError, match="min_max"):
        Normalizer.from_stats({"action": "minmax"}, STATS)
    with pytest.raises(KeyError, match="observation.target_pose"):
        Normalizer.from_stats({"observation.target_pose": "min_max"}, STATS)


def test_sincos_state_and_padding():
    s = torch.randn(3, 29)
    t = transform_state(s, "sincos")
    assert t.shape == (3, 58)
    assert torch.allclose(t[:, :29] ** 2 + t[:, 29:] ** 2, torch.ones(3, 29), atol=1e-6)
    padded, mask = pad_to(t, 64)
    assert padded.shape == (3, 64) and mask[:, :58].all() and not mask[:, 58:].any()
    with pytest.raises(ValueError, match="exceeds"):
        pad_to(torch.zeros(2, 70), 64)
    with pytest.raises(KeyError, match="sincos"):
        transform_state(s, "fourier")


def _obs(names=("ego", "wrist"), size=24):
    rng = np.random.default_rng(0)
    obs = {f"observation.images.{n}": rng.integers(0, 255, (size, size, 3), dtype=np.uint8) for n in names}
    obs["observation.state"] = np.zeros(29, np.float32)
    obs["task"] = "pick up the blue block"
    return obs


def test_camera_slots_accept_both_namings():
    arm, stereo = _obs(("ego", "wrist")), _obs(("left", "right"))
    a, b = camera_slots(arm), camera_slots(stereo)
    assert a[0] is arm["observation.images.ego"] and a[1] is arm["observation.images.wrist"]
    assert b[0] is stereo["observation.images.left"] and b[1] is stereo["observation.images.right"]
    with pytest.raises(KeyError, match="slot 1"):
        camera_slots(_obs(("ego",)))
    batch = to_batch(stereo)
    assert batch["observation.images.ego"].shape == (1, 3, 24, 24)
    assert batch["observation.images.ego"].max() <= 1.0
    px = prepare_images(camera_slots(batch), 32)
    assert px.shape == (1, 2, 3, 32, 32)


def test_byte_tokenizer_is_deterministic_and_padded():
    tok = ByteTokenizer()
    ids, mask = tok(["go", "pick up"], max_length=6)
    assert ids.shape == (2, 6) and mask[0].sum() == 4 and mask[1].sum() == 6
    assert torch.equal(ids, tok(["go", "pick up"], max_length=6)[0])


def test_cap_head_authors_sizes_and_mask():
    head = CAPHead(in_dim=2048).eval()
    convs = [m for m in head.conv if isinstance(m, torch.nn.Conv1d)]
    assert [tuple(c.weight.shape) for c in convs] == [(1024, 2048, 3), (512, 1024, 3)]
    assert any(isinstance(m, torch.nn.BatchNorm1d) for m in head.conv)
    att = [m for m in head.attention if isinstance(m, torch.nn.Conv1d)]
    assert [tuple(c.weight.shape) for c in att] == [(256, 512, 1), (1, 256, 1)]
    assert isinstance(head.attention[-1], torch.nn.Sigmoid)
    lin = [m for m in head.mlp if isinstance(m, torch.nn.Linear)]
    assert [tuple(m.weight.shape) for m in lin] == [(256, 512), (128, 256), (6, 128)]
    assert [m.p for m in head.mlp if isinstance(m, torch.nn.Dropout)] == [0.2, 0.2]
    small = CAPHead(in_dim=128).eval()
    x = torch.randn(2, 10, 128)
    mask = torch.ones(2, 10, dtype=torch.bool)
    mask[:, 7:] = False
    y = small(x, mask)
    x2 = x.clone()
    x2[:, 7:] = 1e3  # padding content must not matter
    assert y.shape == (2, 6) and torch.allclose(small(x2, mask), y, atol=1e-5)
    target = torch.zeros(2, 6)
    assert CAPHead.loss(y, target, torch.tensor([True, False])) == ((y[0] ** 2).mean())


def _expert(**kw):
    cfg = dict(
        backbone_dim=64,
        num_layers=2,
        num_heads=2,
        head_dim=16,
        output_dim=32,
        hidden_size=32,
        num_future_tokens=4,
        num_embodiments=2,
        max_seq_len=32,
        vl_layers=1,
        vl_head_dim=16,
        dropout=0.0,
    )
    cfg.update(kw)
    return FlowMatchingActionExpert(FlowDiTConfig(**cfg))


def test_dit_full_size_shapes_on_meta():
    with torch.device("meta"):
        e = FlowMatchingActionExpert(FlowDiTConfig())
    blocks = e.model.transformer_blocks
    assert len(blocks) == 16 and e.embed_dim == 1536
    for i, b in enumerate(blocks):
        assert b.is_cross == (i % 2 == 0)  # odd blocks self-attention only
        assert b.attn1.to_k.in_features == (2048 if i % 2 == 0 else 1536)
        assert b.attn1.heads == 32 and b.attn1.to_q.out_features == 1536
    assert e.model.proj_out_2.out_features == 1024
    assert tuple(e.future_tokens.weight.shape) == (32, 1536)
    assert len(e.vl_self_attention.transformer_blocks) == 4
    assert e.vl_self_attention.transformer_blocks[0].attn1.heads == 32
    assert tuple(e.action_encoder.W1.W.shape) == (32, 32, 1536)  # 32 embodiments, action padded to 32
    assert tuple(e.action_decoder.layer2.W.shape) == (32, 1024, 32)


def test_tau_sampling_follows_beta_convention():
    e = _expert()
    torch.manual_seed(0)
    tau = e.sample_tau(20000, "cpu")
    assert tau.min() >= -0.001 - 1e-6 and tau.max() <= 1.0
    # tau = (0.999 - Beta(1.5, 1)) / 0.999: E = (0.999 - 0.6) / 0.999, skewed toward noise (small tau)
    assert abs(tau.mean().item() - (0.999 - 0.6) / 0.999) < 0.01


def test_euler_sampler_integrates_from_noise_to_data():
    """With the exact velocity of a point target, K Euler steps from tau=0 land on the target."""
    e = _expert()
    target = torch.randn(1, 16, 32)

    def oracle(x, tau, *args):
        return (target - x) / (1 - tau)[:, None, None]

    e.velocity = oracle
    ctx = torch.zeros(1, 3, 64)
    out = e.sample(
        ctx,
        torch.ones(1, 3, dtype=torch.bool),
        torch.zeros(1, 1, 32),
        torch.zeros(1, dtype=torch.long),
        num_steps=4,
        generator=torch.Generator().manual_seed(0),
    )
    assert torch.allclose(out, target, atol=1e-5)


def test_flow_loss_is_masked_mse_of_velocity():
    """Loss = masked mean of (v_pred - (A - eps))^2: padded steps / dims do not count."""
    e = _expert()
    e.velocity = lambda x, *args: torch.zeros_like(x)
    ctx, m = torch.randn(2, 5, 64), torch.ones(2, 5, dtype=torch.bool)
    st, ids = torch.randn(2, 1, 32), torch.zeros(2, dtype=torch.long)
    actions = torch.randn(2, 16, 32)
    mask = torch.zeros(2, 16, 32, dtype=torch.bool)
    mask[:, :8, :13] = True
    torch.manual_seed(1)
    loss = e.loss(ctx, m, st, actions, mask, ids)
    torch.manual_seed(1)
    noise = torch.randn_like(actions)
    expected = ((actions - noise)[mask] ** 2).mean()
    assert torch.allclose(loss, expected)


@pytest.mark.parametrize("name", ["tiny", "smolvlm_tiny"])
def test_backbones_return_features_and_mask(name):
    bb = registry.build("backbone", name)
    ids, mask = bb.tokenize(["pick up the blue block", "go"])
    out = bb(torch.randn(2, 2, 3, bb.image_size, bb.image_size), ids, mask)
    assert out.features.shape[0] == 2 and out.features.shape[-1] == bb.hidden_size
    assert out.mask.shape == out.features.shape[:2]
    assert out.mask[1].sum() < out.mask[0].sum()  # shorter instruction -> more padding


def test_backbone_freezing_is_a_recipe_option():
    bb = registry.build("backbone", "tiny", tune_vision=False, tune_lm=False)
    assert not any(p.requires_grad for p in bb.vision_model.parameters())
    assert not any(p.requires_grad for p in bb.language_model.parameters())
    assert not any(p.requires_grad for p in bb.mlp1.parameters())  # GR00T: mlp1 follows tune_visual
    bb = registry.build("backbone", "tiny", tune_vision=False, tune_lm=False, tune_connector=True)
    assert all(p.requires_grad for p in bb.mlp1.parameters())


def test_eagle_template_specials_are_one_id_each_and_expand_back_to_the_byte_prompt():
    from u0.backbones.eagle import TEMPLATE_SPECIALS, EaglePrompt

    tok = ByteTokenizer()
    plain = EaglePrompt(tok, 2, 4, 64)
    special = EaglePrompt(tok, 2, 4, 64, template_specials=True)
    text = ["Go to the <img> charging station."]  # an instruction's own text stays bytes
    (a, ma), (b, mb) = plain(text), special(text)
    a, b = a[ma].tolist(), b[mb].tolist()
    ids = {ByteTokenizer.offset + 0xF8 + i: s for i, s in enumerate(TEMPLATE_SPECIALS)}
    assert sum(x in ids for x in b) == 3 + 2 + 2 + 2  # im_start x3, im_end x2, <img> x2, </img> x2
    expanded = []
    for x in b:
        expanded += [c + ByteTokenizer.offset for c in ids[x].encode()] if x in ids else [x]
    assert expanded == a
    assert len(b) == len(a) - (3 * 11 + 2 * 9 + 2 * 4 + 2 * 5)  # each special: its bytes - 1 ids fewer
    assert max(b) < tok.vocab_size + 1  # no new vocabulary: the LM's embedding is unchanged
