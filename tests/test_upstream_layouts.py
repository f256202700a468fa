"""Contract tests against the released checkpoints' layouts (tests/fixtures/upstream/*.json, derived from the
upstream classes by scripts/make_upstream_manifests.py): each paper-scale recipe, built on the meta device,
takes every key of its release through the project's own loader with the same shape -- strictly: what
is missing, extra or mis-shaped raises one error naming the keys, and only the documented ignore list of
unused upstream weights is dropped."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest
import torch

import baselines  # noqa: F401  (registers the baselines)
from baselines.openvla.modeling_openvla import openvla_ignore, openvla_release_state
from baselines.openvla.processor_openvla import ActionTokenizer
from baselines.pi05.modeling_pi05 import PI05_IGNORE, pi05_release_state
from baselines.testing import meta_policy
from u0.backbones.eagle import groot_backbone_ignore, groot_backbone_state
from u0.groot_weights import CAP_IGNORE, groot_action_state
from u0.weights import LayoutMismatchError, manifest_state

DATA = Path(__file__).parent / "fixtures" / "upstream"


def release(*names: str) -> dict[str, torch.Tensor]:
    out: dict[str, torch.Tensor] = {}
    for name in names:
        out.update(manifest_state(DATA / f"{name}.json"))
    return out


def ignored(state, rules) -> list[str]:
    return [k for k in state if any(r.matches(k) for r in rules)]


def numel(state) -> int:
    return sum(t.numel() for t in state.values())


@pytest.fixture(scope="module")
def u0_full():
    return meta_policy("u0_full")


@pytest.fixture(scope="module")
def groot_n15():
    return meta_policy("groot_n15")


def groot_map(policy, state, log=lambda *_: None) -> dict:
    return {
        **{f"backbone.{k}": v for k, v in groot_backbone_state(state, policy.backbone, "release").items()},
        **groot_action_state(state, policy, "release", log=log),
    }


def test_manifests_record_their_provenance():
    for path in sorted(DATA.glob("*.json")):
        data = json.loads(path.read_text())
        assert data["source"] and data["num_tensors"] == len(data["keys"]) > 0, path.name
        assert any("meta device" in s for s in data["source"]), path.name


def test_u0_full_takes_every_key_of_the_authors_release(u0_full):
    state = release("groot_n15", "u0_cap_head")
    mapped = groot_map(u0_full, state)
    own = u0_full.state_dict()
    assert set(mapped) == set(own)  # every U0 weight comes from the release
    assert all(tuple(v.shape) == tuple(own[k].shape) for k, v in mapped.items())
    dropped = ignored(state, groot_backbone_ignore(12))
    assert len(mapped) + len(dropped) == len(state)  # every release key is used or on the ignore list
    head = "backbone.eagle_model.vision_model.vision_model.head."
    assert len([k for k in dropped if k.startswith(head)]) == 11  # SigLIP's pooling head
    assert set(dropped) - {k for k in dropped if k.startswith(head)} == {
        "backbone.eagle_model.language_model.lm_head.weight"
    }
    assert u0_full.backbone.mlp1[0].weight.shape == (2048, 1152)  # no pixel shuffle, one layer
    assert u0_full.backbone.tokens_per_image == 256
    # GR00T N1.5's kept parts (no SigLIP head, no LM head) sum to ~2.40 B parameters
    kept = numel(mapped) - numel({k: v for k, v in mapped.items() if k.startswith("cap.")})
    assert 2.39e9 < kept < 2.41e9, kept


def test_u0_full_from_nvidia_release_starts_cap_from_scratch(u0_full):
    said = []
    mapped = groot_map(u0_full, release("groot_n15"), log=said.append)
    assert not any(k.startswith("cap.") for k in mapped) and "random init" in said[0]
    assert set(mapped) == {k for k in u0_full.state_dict() if not k.startswith("cap.")}


def test_groot_n15_takes_the_nvidia_release_and_ignores_a_u0_cap_head(groot_n15):
    assert set(groot_map(groot_n15, release("groot_n15"))) == set(groot_n15.state_dict())
    state = release("groot_n15", "u0_cap_head")
    assert set(groot_map(groot_n15, state)) == set(groot_n15.state_dict())
    assert len(ignored(state, [CAP_IGNORE])) == 24


def test_pi05_takes_every_key_of_lerobots_pi05_layout():
    policy = meta_policy("pi05")
    state = release("pi05")
    mapped = pi05_release_state(state, policy, "release")
    assert set(mapped) == set(policy.state_dict())
    assert len(mapped) + len(ignored(state, PI05_IGNORE)) == len(state) == 813
    assert policy.vlm.language_model.embed_tokens.weight.shape == (257152, 2048)
    assert policy.expert.action_in_proj.weight.shape == (1024, 32)  # actions padded to 32 as upstream
    # a file that keeps only the LM-head name of the tied embedding pair still loads
    state.pop("model.paligemma_with_expert.paligemma.model.language_model.embed_tokens.weight")
    assert set(pi05_release_state(state, policy, "release")) == set(policy.state_dict())


def test_openvla_takes_every_key_of_openvla_7b():
    vlm = meta_policy("openvla", ["policy.lora=null"]).vlm  # the release loads before LoRA is injected
    state = release("openvla_7b")
    mapped = openvla_release_state(state, vlm, "release")
    assert set(mapped) == set(vlm.state_dict())
    dropped = ignored(state, openvla_ignore(vlm))
    assert len(mapped) + len(dropped) == len(state)
    assert "vision_backbone.featurizer.blocks.0.ls1.scale_factor" in state  # OpenVLA's LayerScale name
    assert "vision_backbone.featurizer.blocks.0.ls1.gamma" in mapped  # timm's
    assert any(k.startswith("vision_backbone.fused_featurizer.attn_pool.") for k in dropped)
    assert {k for k in dropped if ".blocks." in k} == {
        k for k in state if ".featurizer.blocks.23." in k or ".fused_featurizer.blocks.26." in k
    }


# --- bad input: one error naming the keys, never a partial load ----------------------------------------
def test_missing_unexpected_and_misshaped_keys_are_named(groot_n15):
    state = release("groot_n15")
    gone = "action_head.model.proj_out_2.weight"
    state.pop(gone)
    state["action_head.extra.weight"] = torch.empty(3, device="meta")
    state["action_head.future_tokens.weight"] = torch.empty(31, 1536, device="meta")
    with pytest.raises(LayoutMismatchError) as err:
        groot_action_state(state, groot_n15, "ckpt")
    text = str(err.value)
    assert "1 missing: action_expert.model.proj_out_2.weight" in text
    assert "1 unexpected: action_expert.extra.weight" in text
    assert "action_expert.future_tokens.weight (31, 1536) vs (32, 1536)" in text


def test_wrong_family_checkpoint_is_one_error_with_counts(u0_full):
    with pytest.raises(LayoutMismatchError) as err:
        groot_backbone_state(release("openvla_7b"), u0_full.backbone, "/ckpt/openvla-7b")
    text = str(err.value)
    assert "/ckpt/openvla-7b" in text and f"{len(u0_full.backbone.state_dict())} missing" in text
    assert "982 unexpected: vision_backbone.featurizer.cls_token" in text and "more)" in text
    with pytest.raises(LayoutMismatchError, match="missing"):
        pi05_release_state(release("groot_n15"), meta_policy("pi05_tiny"), "x")


def test_tiny_recipes_share_the_paper_code_path(u0_full):
    """The tiny models are the same classes at small widths: the same key set up to layer indices."""

    def shape_free(module):
        return {re.sub(r"\.\d+\.", ".N.", k) for k in module.state_dict()}

    assert shape_free(meta_policy("u0_tiny")) == shape_free(u0_full)
    assert shape_free(meta_policy("pi05_tiny")) == shape_free(meta_policy("pi05"))
    assert shape_free(meta_policy("openvla_tiny").vlm) == shape_free(
        meta_policy("openvla", ["policy.lora=null"]).vlm
    )


def test_openvla_recipe_is_lora_rank_32_and_the_full_fine_tune_a_variant():
    lora = meta_policy("openvla")
    trainable = [n for n, p in lora.named_parameters() if p.requires_grad]
    assert trainable and all(".lora_A." in n or ".lora_B." in n for n in trainable)
    assert lora.vlm.language_model.model.layers[0].self_attn.q_proj.lora_A["default"].weight.shape == (
        32,
        4096,
    )
    assert not any("lm_head.lora" in n for n in trainable)
    assert any("vision_backbone.featurizer" in n for n in trainable)  # "all-linear": the towers too
    full = meta_policy("openvla_full")
    assert all(p.requires_grad for p in full.parameters())


# --- independent re-computations of upstream behaviour -------------------------------------------------
def test_eagle_prompt_is_groots_chat_template_with_image_context_tokens():
    """GR00T's processor: Eagle's chat template (system turn, user turn with one ``<image i><img>`` +
    256 x ``<IMG_CONTEXT>`` + ``</img>`` per camera before the instruction, generation prompt), left
    padding. Tiny: the byte tokenizer spells the same text (each template special one id, as in Eagle's
    vocabulary), 16 context ids per 64 px image."""
    from u0 import registry
    from u0.backbones.eagle import TEMPLATE_SPECIALS
    from u0.tokenizer import ByteTokenizer

    bb = registry.build("backbone", "tiny")
    ids, mask = bb.tokenize(["Pick up the blue block", "go"])
    ctx = bb.prompt.image_token_id
    assert ctx == ByteTokenizer.vocab_size and (ids == ctx).sum(1).tolist() == [32, 32]
    assert not mask[1, 0] and mask[:, -1].all()  # left padding
    row = ids[0][mask[0]].tolist()
    special = {ByteTokenizer.offset + 0xF8 + k: t for k, t in enumerate(TEMPLATE_SPECIALS)}
    text = "".join(special.get(i) or ("#" if i == ctx else chr(i - 3)) for i in row)
    expected = (
        "<|im_start|>system\nYou are a helpful assistant.<|im_end|>\n<|im_start|>user\n"
        + "".join(f"<image {i}><img>" + "#" * 16 + "</img>" for i in (1, 2))
        + "Pick up the blue block<|im_end|>\n<|im_start|>assistant\n"
    )
    assert text == expected
    out = bb(torch.randn(2, 2, 3, 64, 64), ids, mask)
    assert out.features.shape[:2] == ids.shape and torch.isfinite(out.features).all()


@pytest.mark.skipif(
    not os.environ.get("EAGLE_TOKENIZER_DIR"),
    reason="set EAGLE_TOKENIZER_DIR to gr00t/model/backbone/eagle2_hg_model of an Isaac-GR00T N1.5 checkout",
)
def test_eagle_prompt_matches_groots_template_with_the_real_tokenizer():
    """With GR00T's own tokenizer files and chat_template.json: the processor's rendering (jinja template,
    then ``<image-i>`` -> ``<image i><img>`` + 256 x ``<IMG_CONTEXT>`` + ``</img>``) tokenises to our ids."""
    import jinja2

    from u0.backbones.eagle import EaglePrompt
    from u0.tokenizer import LocalHFTokenizer

    folder = Path(os.environ["EAGLE_TOKENIZER_DIR"])
    tok = LocalHFTokenizer(folder)
    template = json.loads((folder / "chat_template.json").read_text())["chat_template"]
    text = "pick up the blue block"
    images = [{"type": "image", "image": None}] * 2
    messages = [{"role": "user", "content": [*images, {"type": "text", "text": text}]}]
    rendered = jinja2.Template(template).render(messages=messages, add_generation_prompt=True)
    for i in (1, 2):
        rendered = rendered.replace(f"<image-{i}>", f"<image {i}><img>" + "<IMG_CONTEXT>" * 256 + "</img>")
    ids, mask = EaglePrompt(tok, 2, 256, 64)([text])
    assert tok.vocab_size == 151680
    assert ids[0][mask[0]].tolist() == tok._tok(rendered, add_special_tokens=False)["input_ids"]


def test_action_tokens_run_down_from_the_vocabulary_end_as_openvla():
    """OpenVLA's ActionTokenizer, written out with numpy: id = vocab - digitize(a, linspace(-1, 1, 256)),
    decoded through the 255 bin centres at clip(vocab - id - 1, 0, 254)."""
    vocab = 32000
    actions = np.concatenate([np.linspace(-1.2, 1.2, 997), [-1.0, 1.0, 0.0]]).astype(np.float32)
    bins = np.linspace(-1, 1, 256)
    centers = (bins[:-1] + bins[1:]) / 2
    ids = vocab - np.digitize(np.clip(actions, -1, 1), bins)
    decoded = centers[np.clip(vocab - ids - 1, 0, 254)]
    tok = ActionTokenizer(vocab, 256)
    ours = tok.encode(torch.from_numpy(actions))
    np.testing.assert_array_equal(ours.numpy(), ids)
    np.testing.assert_allclose(tok.decode(ours).numpy(), decoded, atol=1e-6)
    assert int(tok.encode(torch.tensor([-1.0]))) == 31999 and int(tok.encode(torch.tensor([1.0]))) == 31744
