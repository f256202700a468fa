"""OpenVLA baseline: token layout, bins, KV-cache decoding, checkpoint round trip, paper size."""

import numpy as np
import pytest
import torch

from baselines.openvla import ActionTokenizer, OpenVLAPolicy
from baselines.testing import meta_policy, tiny_policy
from u0 import load_policy
from u0.processor import to_batch
from u0.testing import synthetic_observation


@pytest.fixture(scope="module")
def tiny():
    return tiny_policy("openvla_tiny")


def _batch(n=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    obs = [to_batch(synthetic_observation(i, 2 * i)) for i in range(n)]
    batch = {k: torch.cat([o[k] for o in obs]) for k in obs[0] if k != "task"}
    batch["task"] = [o["task"][0] for o in obs]
    batch["action"] = torch.rand(n, 1, 13, generator=g) * 2 - 1
    return batch


def test_forward_backward_and_predict_shapes(tiny):
    assert tiny.control_mode == "async" and tiny.chunk_size == 1 and tiny.n_action_steps == 1
    loss, logs = tiny(_batch())
    loss.backward()
    assert torch.isfinite(loss) and {"loss", "token_accuracy", "l1"} <= set(logs)
    assert all(p.grad is not None for p in tiny.parameters() if p.requires_grad)
    tiny.zero_grad()
    chunk = tiny.predict_action_chunk(synthetic_observation(0, 3))
    assert chunk.shape == (1, 13) and chunk.dtype == np.float32
    tiny.reset()
    assert tiny.select_action(synthetic_observation(0, 3)).shape == (13,)


def test_action_tokens_are_the_last_256_ids_and_round_trip_within_half_a_bin(tiny):
    tok = tiny.action_tokenizer
    assert tok.vocab_end == tiny.vlm.vocab_size == 515 and tok.first_id == 515 - 256
    x = torch.linspace(-1, 1, 10001)
    ids = tok.encode(x)
    assert int(ids.min()) == tok.first_id and int(ids.max()) == tok.vocab_end - 1
    width = 2 / 255  # OpenVLA: 256 edges, 255 intervals
    assert float((tok.decode(ids) - x).abs().max()) <= width / 2 + 1e-6
    # paper scale: ids 31999 (lowest action) down to 31744 of Llama's 32000 (the padded 32064 never used)
    big = ActionTokenizer(32000)
    assert int(big.encode(torch.tensor(-1.0))) == 31999 and int(big.encode(torch.tensor(1.0))) == 31744


def test_q01_q99_normalisation_clips_outliers_into_the_end_bins():
    stats = {
        "action": {
            "min": np.full(13, -3.0),
            "max": np.full(13, 3.0),
            "q01": np.full(13, -0.5),
            "q99": np.full(13, 0.5),
        }
    }
    p = tiny_policy("openvla_tiny", stats=stats)
    labels = p._action_labels({"action": torch.tensor([[[2.0] * 13], [[-0.5] * 13]])})
    assert (labels[0] == p.action_tokenizer.first_id).all() and (  # bins count down from the end
        labels[1] == p.action_tokenizer.vocab_end - 1
    ).all()


def test_sequence_is_bos_then_patches_then_prompt_without_specials(tiny):
    """Prismatic splices the patches in right after the BOS; the prompt follows without BOS/EOS."""
    batch = _batch()
    prefix, mask = tiny.prefix(batch)
    bos = tiny.vlm.embed_tokens(torch.tensor([tiny.vlm.bos_id]))[0]
    torch.testing.assert_close(prefix[:, 0], bos.expand(prefix.shape[0], -1))
    patches = tiny.vlm.num_cameras * tiny.vlm.tokens_per_image
    assert mask[:, : 1 + patches].all()
    from baselines.openvla.processor_openvla import build_prompts, tokenize_prompts

    ids, m = tokenize_prompts(
        tiny.vlm.tokenizer, build_prompts(batch["task"], tiny.config.prompt), tiny.vlm.max_text_tokens
    )
    real = ids[m]
    assert not (real == tiny.vlm.bos_id).any() and not (real == tiny.vlm.tokenizer.eos_id).any()
    assert prefix.shape[1] == 1 + patches + ids.shape[1]


def test_padded_prompt_row_decodes_as_it_does_alone(tiny):
    """Batched rows with shorter prompts (left padding, positions from the mask) equal their solo result."""
    batch = _batch(3)
    batch["task"] = ["go", "pick up the blue block near the pipe", "swim"]
    together = tiny.sample_actions(batch)
    for i in range(3):
        solo = {k: (v[i : i + 1] if torch.is_tensor(v) else [v[i]]) for k, v in batch.items()}
        torch.testing.assert_close(tiny.sample_actions(solo), together[i : i + 1])


def test_kv_cache_decoding_equals_full_recomputation(tiny):
    batch = _batch(2, seed=1)
    assert torch.equal(
        tiny.sample_actions(batch, use_cache=True), tiny.sample_actions(batch, use_cache=False)
    )


def test_training_targets_are_teacher_forced_next_tokens(tiny):
    """The loss is the CE of the 13 action tokens: a model made to emit exactly them has ~zero loss."""
    batch = _batch(2, seed=2)
    labels = tiny._action_labels(batch)
    prefix, mask = tiny.prefix(batch)
    emb = torch.cat([prefix, tiny.vlm.embed_tokens(labels)], 1)
    full = torch.cat([mask, torch.ones_like(labels, dtype=torch.bool)], 1)
    from baselines.common import positions_from_mask

    logits = tiny.vlm.language_model(
        inputs_embeds=emb, attention_mask=full.long(), position_ids=positions_from_mask(full)
    ).logits
    ref = torch.nn.functional.cross_entropy(
        logits[:, prefix.shape[1] - 1 : -1].reshape(-1, logits.shape[-1]), labels.reshape(-1)
    )
    loss, _ = tiny(batch)
    torch.testing.assert_close(loss, ref)


def test_save_load_identical_actions(tmp_path, tiny):
    path = tiny.save_pretrained(tmp_path / "ckpt")
    obs = synthetic_observation(1, 4)
    for loader in (OpenVLAPolicy.from_pretrained, load_policy):
        back = loader(path)
        assert isinstance(back, OpenVLAPolicy) and back.control_mode == "async"
        assert np.array_equal(back.predict_action_chunk(obs), tiny.predict_action_chunk(obs))


def test_paper_scale_on_meta_device():
    p = meta_policy("openvla_full")  # the base model (recipe=openvla adds LoRA adapters on top)
    parts = p.parameter_breakdown()
    total = sum(x.numel() for x in p.parameters())
    print("openvla parameters:", total, parts)
    vb = p.vlm.vision_backbone
    assert vb.featurizer.embed_dim == 1024 and vb.fused_featurizer.embed_dim == 1152
    assert vb.num_patches == 256 and len(vb.featurizer.blocks) == 23 and len(vb.fused_featurizer.blocks) == 26
    assert p.vlm.hidden_size == 4096 and len(p.vlm.language_model.model.layers) == 32
    llama = 32064 * 4096 * 2 + 32 * (4 * 4096**2 + 3 * 4096 * 11008 + 2 * 4096) + 4096
    assert parts["llm"] == llama
    assert parts["projector"] == 2176 * 8704 + 8704 + 8704 * 4096 + 4096 + 4096 * 4096 + 4096
    assert sum(parts.values()) == total
    assert 7.0e9 < total < 7.8e9  # "OpenVLA 7B" (7.5B published, with the unused last ViT blocks)


def test_oft_mask_is_causal_prefix_and_bidirectional_action_block():
    from baselines.openvla import oft_attention_mask

    pm = torch.tensor([[True, True, False]])
    m = oft_attention_mask(pm, 2, torch.float32)[0, 0] == 0  # (5, 5) allowed
    assert m[0].tolist() == [True, False, False, False, False]  # causal prefix
    assert m[3].tolist() == [True, True, False, True, True] and m[4].tolist() == m[3].tolist()
    assert not m[:2, 3:].any() and m[2].tolist() == [False, False, True, False, False]


def test_oft_forward_backward_chunk_and_round_trip(tmp_path):
    from baselines.openvla import OpenVLAOFTPolicy

    p = tiny_policy("openvla_oft_tiny")
    assert p.control_mode == "chunk" and p.chunk_size == 16
    batch = _batch(2)
    batch["action"] = torch.rand(2, 16, 13) * 2 - 1
    loss, _ = p(batch)
    loss.backward()
    assert torch.isfinite(loss) and p.action_head.fc1.weight.grad is not None
    obs = synthetic_observation(0, 2)
    chunk = p.predict_action_chunk(obs)
    assert chunk.shape == (16, 13)
    back = load_policy(p.save_pretrained(tmp_path / "oft"))
    assert isinstance(back, OpenVLAOFTPolicy) and np.array_equal(back.predict_action_chunk(obs), chunk)


def test_oft_paper_scale_on_meta_device():
    p = meta_policy("openvla_oft")
    head = sum(x.numel() for x in p.action_head.parameters())
    total = sum(x.numel() for x in p.parameters())
    print("openvla_oft parameters:", total, "action head:", head)
    d, a = 4096, 13
    ln = 2 * a * d + 2 * d * 3  # layer_norm1 + (2 block norms + layer_norm2)
    assert head == ln + (a * d * d + d) + 2 * (d * d + d) + (d * a + a)
    assert total == sum(x.numel() for x in p.vlm.parameters()) + head


def test_lora_policy_saves_and_reloads_with_its_adapters(tmp_path):
    p = tiny_policy("openvla_tiny", ["+policy.lora={rank: 4}"])
    with torch.no_grad():  # lora_B starts at zero: give the adapters an effect
        for name, q in p.named_parameters():
            if "lora_B" in name:
                q.normal_()
    p.save_pretrained(tmp_path / "lora")
    back = load_policy(tmp_path / "lora")
    obs = synthetic_observation(0, 1)
    assert np.array_equal(back.predict_action_chunk(obs), p.predict_action_chunk(obs))
    assert all(("lora_" in n) == q.requires_grad for n, q in back.named_parameters())
