"""Eagle 2.5 (GR00T N1.5's VLM) rebuilt from transformers' SigLIP and Qwen3 classes, in the release's layout.

Images -> SigLIP (224 px, patch 14: 256 patch tokens) -> one-layer connector ``mlp1 = Linear(1152, 2048)``
(GR00T N1.5's Eagle config: ``mlp_connector_layers: 1``, ``use_pixel_shuffle: false``) -> LM width. The
tokens enter the Qwen3 LM (cut after ``select_layer`` layers; GR00T keeps 12 of 28) as GR00T's processor
lays them out: the Qwen3 chat template, each camera as ``<image i><img>`` + 256 ``<IMG_CONTEXT>`` +
``</img>`` inside the user turn, then the instruction (see :class:`EaglePrompt`); the image features replace
the ``<IMG_CONTEXT>`` embeddings. ``eagle2_5`` is the paper size (vocabulary 151680); ``tiny`` is the same
code path at small widths (byte tokenizer + one ``<IMG_CONTEXT>`` id, 16 tokens per 64 px image).

Weights: ``checkpoint=<folder>`` loads a local GR00T N1.5 checkpoint strictly (``load_groot_backbone``).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import nn
from transformers import Qwen3Config, Qwen3Model, SiglipVisionConfig, SiglipVisionModel

from u0.backbones.base import Backbone, BackboneOutput
from u0.registry import register
from u0.tokenizer import ByteTokenizer, WordTokenizer, make_tokenizer
from u0.weights import Ignore, match_state, read_safetensors_folder, rename

# Published sizes: SigLIP so400m-patch14-224 and Qwen3-1.7B with Eagle's added tokens (151680 ids).
EAGLE_VISION = dict(
    hidden_size=1152,
    intermediate_size=4304,
    num_hidden_layers=27,
    num_attention_heads=16,
    image_size=224,
    patch_size=14,
    vision_use_head=False,  # the release stores SigLIP's pooling head; GR00T reads the patch tokens
)
EAGLE_TEXT = dict(
    vocab_size=151680,
    hidden_size=2048,
    intermediate_size=6144,
    num_hidden_layers=28,
    num_attention_heads=16,
    num_key_value_heads=8,
    head_dim=128,
    max_position_embeddings=40960,
    rms_norm_eps=1e-6,
    rope_theta=1000000.0,
    tie_word_embeddings=True,
)
TINY_VISION = dict(
    hidden_size=64,
    intermediate_size=128,
    num_hidden_layers=2,
    num_attention_heads=4,
    image_size=64,
    patch_size=16,
    vision_use_head=False,
)
TINY_TEXT = dict(
    vocab_size=ByteTokenizer.vocab_size + 1,  # bytes + the <IMG_CONTEXT> id
    hidden_size=128,
    intermediate_size=256,
    num_hidden_layers=2,
    num_attention_heads=4,
    num_key_value_heads=2,
    head_dim=32,
    max_position_embeddings=512,
    rms_norm_eps=1e-6,
    tie_word_embeddings=True,
)
IMAGE_CONTEXT = "<IMG_CONTEXT>"
# Eagle's chat template (chat_template.json) with add_generation_prompt, images before the text.
SYSTEM_TURN = "<|im_start|>system\nYou are a helpful assistant.<|im_end|>\n<|im_start|>user\n"
ASSISTANT_TURN = "<|im_end|>\n<|im_start|>assistant\n"
TEMPLATE_SPECIALS = ("<|im_start|>", "<|im_end|>", "<img>", "</img>")  # single tokens in Eagle's vocabulary


class EaglePrompt:
    """Instruction texts -> ids/mask of GR00T's full prompt: chat template + image placeholders + text.

    The instruction alone is truncated to ``max_text_tokens``; rows are left-padded (GR00T sets the
    tokenizer's ``padding_side = "left"``). Every row holds exactly ``num_cameras * tokens_per_image``
    ``<IMG_CONTEXT>`` ids, which the backbone replaces.
    """

    def __init__(
        self,
        tokenizer,
        num_cameras: int,
        tokens_per_image: int,
        max_text_tokens: int,
        template_specials: bool = False,
    ):
        self.tokenizer = tokenizer
        self.template_specials = template_specials
        self.num_cameras, self.tokens_per_image = num_cameras, tokens_per_image
        self.max_text_tokens = max_text_tokens
        if isinstance(tokenizer, ByteTokenizer):  # and WordTokenizer: the first id past the vocabulary
            self.image_token_id = tokenizer.vocab_size
        else:
            self.image_token_id = tokenizer._tok.convert_tokens_to_ids(IMAGE_CONTEXT)
            if self.image_token_id is None or self.image_token_id == tokenizer._tok.unk_token_id:
                raise ValueError(f"tokenizer has no {IMAGE_CONTEXT} token (not an Eagle/GR00T tokenizer)")
        self.pad_id = tokenizer.pad_id
        head = self._template(SYSTEM_TURN)
        for i in range(num_cameras):
            head += self._template(f"<image {i + 1}><img>") + [self.image_token_id] * tokens_per_image
            head += self._template("</img>")
        self._head, self._tail = head, self._template(ASSISTANT_TURN)

    def _template(self, text: str) -> list[int]:
        """The template's ids. With ``template_specials`` the byte tokenizer gives each of the template's
        special tokens one id, as Eagle's own tokenizer does (``<|im_start|>`` is one token there, 12 bytes
        here): the ids of the byte values 0xF8-0xFB, which never occur in UTF-8 text, so the vocabulary
        stays the same and no instruction can produce them."""
        if not (self.template_specials and isinstance(self.tokenizer, ByteTokenizer)):
            return self._text(text)
        ids: list[int] = []
        for part in re.split(f"({'|'.join(map(re.escape, TEMPLATE_SPECIALS))})", text):
            if part in TEMPLATE_SPECIALS:
                ids.append(ByteTokenizer.offset + 0xF8 + TEMPLATE_SPECIALS.index(part))
            elif part:
                ids += self._text(part)
        return ids

    def _text(self, text: str) -> list[int]:
        if isinstance(self.tokenizer, ByteTokenizer):
            return self.tokenizer.piece_ids(text)
        return list(self.tokenizer._tok.encode(text, add_special_tokens=False))

    def __call__(self, texts, max_length: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        limit = self.max_text_tokens if max_length is None else max_length
        rows = [self._head + self._text(t)[:limit] + self._tail for t in texts]
        length = max(len(r) for r in rows)
        ids = torch.full((len(rows), length), self.pad_id, dtype=torch.long)
        mask = torch.zeros((len(rows), length), dtype=torch.bool)
        for i, r in enumerate(rows):
            ids[i, length - len(r) :] = torch.tensor(r, dtype=torch.long)
            mask[i, length - len(r) :] = True
        return ids, mask


@dataclass
class EagleBackboneConfig:
    vision: dict[str, Any] = field(default_factory=lambda: dict(EAGLE_VISION))
    text: dict[str, Any] = field(default_factory=lambda: dict(EAGLE_TEXT))
    select_layer: int = 12  # LM layers kept; features = output of this layer (after the final norm)
    num_cameras: int = 2
    max_text_tokens: int = 64  # the instruction's tokens (the template and image tokens come on top)
    template_specials: bool = False  # byte tokenizer: the chat template's special tokens as one id each
    checkpoint: str | None = None  # local GR00T N1.5 folder
    tokenizer: str | None = None  # None: the checkpoint's tokenizer (paper) or the byte tokenizer (tiny)
    tune_vision: bool = False  # GR00T N1.5 fine-tuning: tune_visual=False (vision tower and mlp1 frozen)
    tune_lm: bool = False  # GR00T N1.5 fine-tuning: tune_llm=False
    tune_connector: bool | None = None  # None: follows tune_vision, as GR00T's tune_visual does
    attn_implementation: str = "sdpa"


class EagleBackbone(Backbone):
    def __init__(self, cfg: EagleBackboneConfig):
        super().__init__()
        self.cfg = cfg
        vision_cfg = SiglipVisionConfig(**cfg.vision)
        text_cfg = Qwen3Config(**{**cfg.text, "num_hidden_layers": cfg.select_layer})
        vision_cfg._attn_implementation = cfg.attn_implementation
        text_cfg._attn_implementation = cfg.attn_implementation
        self.vision_model = SiglipVisionModel(vision_cfg)
        self.mlp1 = nn.Sequential(nn.Linear(vision_cfg.hidden_size, text_cfg.hidden_size))
        self.language_model = Qwen3Model(text_cfg)
        self.hidden_size = text_cfg.hidden_size
        self.image_size = vision_cfg.image_size
        self.num_cameras = cfg.num_cameras
        self.max_text_tokens = cfg.max_text_tokens
        self.tokens_per_image = (vision_cfg.image_size // vision_cfg.patch_size) ** 2
        tok_spec = cfg.tokenizer if cfg.tokenizer is not None else cfg.checkpoint
        self.tokenizer = make_tokenizer(tok_spec)
        self.prompt = EaglePrompt(
            self.tokenizer, cfg.num_cameras, self.tokens_per_image, cfg.max_text_tokens, cfg.template_specials
        )
        needed = max(self.tokenizer.vocab_size, self.prompt.image_token_id + 1)
        if needed > text_cfg.vocab_size:
            raise ValueError(f"tokenizer needs {needed} ids but the LM vocab is {text_cfg.vocab_size}")
        if cfg.checkpoint:
            load_groot_backbone(self, cfg.checkpoint)
        self.set_trainable(cfg.tune_vision, cfg.tune_lm)
        tune_connector = cfg.tune_vision if cfg.tune_connector is None else cfg.tune_connector
        self.mlp1.requires_grad_(tune_connector)

    def tokenize(self, texts: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
        return self.prompt(texts)

    def vision_modules(self) -> list[nn.Module]:
        return [self.vision_model]

    def language_modules(self) -> list[nn.Module]:
        return [self.language_model]

    def encode_images(self, pixel_values: torch.Tensor) -> torch.Tensor:
        """(B, N, 3, S, S) -> (B, N * tokens_per_image, D): SigLIP patch tokens through ``mlp1``."""
        b, n = pixel_values.shape[:2]
        flat = pixel_values.flatten(0, 1).to(self.vision_model.dtype)
        vit = self.vision_model(pixel_values=flat).last_hidden_state  # (B*N, P, C)
        return self.mlp1(vit).reshape(b, n * vit.shape[1], -1)

    def forward(self, pixel_values, input_ids, attention_mask) -> BackboneOutput:
        image_tokens = self.encode_images(pixel_values)
        embeds = self.language_model.get_input_embeddings()(input_ids).to(image_tokens.dtype)
        is_image = input_ids == self.prompt.image_token_id
        if int(is_image.sum()) != image_tokens.shape[0] * image_tokens.shape[1]:
            raise ValueError(
                f"{int(is_image.sum())} {IMAGE_CONTEXT} ids for {image_tokens.shape[1]} image tokens x "
                f"{image_tokens.shape[0]} rows: build input_ids with backbone.tokenize"
            )
        embeds = embeds.masked_scatter(is_image[..., None], image_tokens)
        mask = attention_mask.bool()
        out = self.language_model(inputs_embeds=embeds, attention_mask=mask.long())
        return BackboneOutput(features=out.last_hidden_state, mask=mask)


# ---- GR00T N1.5 checkpoint loading ---------------------------------------------------------------
# Key prefixes in GR00T N1.5's model-*.safetensors -> this module's names. The release was written with
# transformers 4.51, whose SiglipVisionModel nests the transformer once more (``vision_model.vision_model``).
GROOT_BACKBONE_PREFIXES = {
    "backbone.eagle_model.vision_model.vision_model.": "vision_model.",
    "backbone.eagle_model.mlp1.": "mlp1.",
    "backbone.eagle_model.language_model.model.": "language_model.",
}


def groot_backbone_ignore(select_layer: int) -> list[Ignore]:
    """Release weights the backbone does not use (documented in docs/u0.md)."""
    kept = "|".join(str(i) for i in range(select_layer))
    return [
        Ignore(r"backbone\.eagle_model\.vision_model\.vision_model\.head\..*", "SigLIP pooling head"),
        Ignore(r"backbone\.eagle_model\.language_model\.lm_head\.weight", "LM head (tied; no text logits)"),
        Ignore(
            rf"backbone\.eagle_model\.language_model\.model\.layers\.(?!(?:{kept})\.)\d+\..*",
            f"LM layers past select_layer={select_layer}",
        ),
    ]


def groot_backbone_state(release: dict[str, torch.Tensor], backbone: EagleBackbone, source) -> dict:
    """The backbone's part of a GR00T N1.5 state dict under this module's names; raises on any mismatch."""
    part = {k: v for k, v in release.items() if k.startswith("backbone.")}
    state, unmatched = rename(part, GROOT_BACKBONE_PREFIXES, groot_backbone_ignore(backbone.cfg.select_layer))
    if not part:  # another family's checkpoint: show what it holds
        unmatched = list(release)
    match_state(backbone.state_dict(), state, "GR00T N1.5 backbone", source, unmatched)
    return state


def load_groot_backbone(backbone: EagleBackbone, folder: str | os.PathLike) -> None:
    """Load the VLM part of a local GR00T N1.5 checkpoint strictly (LM layers past ``select_layer`` and
    the unused heads are dropped by name; anything else missing, extra or mis-shaped raises)."""
    state = groot_backbone_state(read_safetensors_folder(folder, "GR00T N1.5"), backbone, folder)
    backbone.load_state_dict(state, strict=True)


def _make(defaults_vision, defaults_text, default_layer, **kwargs) -> EagleBackbone:
    vision = {**defaults_vision, **kwargs.pop("vision", {})}
    text = {**defaults_text, **kwargs.pop("text", {})}
    kwargs.setdefault("select_layer", default_layer)
    try:
        cfg = EagleBackboneConfig(vision=vision, text=text, **kwargs)
    except TypeError as err:
        valid = ", ".join(EagleBackboneConfig.__dataclass_fields__)
        raise TypeError(f"{err}; valid eagle backbone options: {valid}") from None
    return EagleBackbone(cfg)


@register("backbone", "eagle2_5")
def eagle2_5(**kwargs) -> EagleBackbone:
    """GR00T N1.5's Eagle 2.5 VLM at the published sizes (2048-d features from LM layer 12)."""
    return _make(EAGLE_VISION, EAGLE_TEXT, 12, **kwargs)


@register("backbone", "tiny")
def tiny(**kwargs) -> EagleBackbone:
    """Same code path as ``eagle2_5``, random init, 128-d, 16 vision tokens per camera: fits a CPU.

    Random init has nothing to keep frozen, so the tiny recipes tune everything."""
    kwargs.setdefault("tune_vision", True)
    kwargs.setdefault("tune_lm", True)
    # Bytes: the longest USIM instruction is ~100 (tests/test_instruction_fit.py); the template's special
    # tokens one id each, as in Eagle's vocabulary. Checkpoints from before both set 48 / False.
    kwargs.setdefault("max_text_tokens", 128)
    kwargs.setdefault("template_specials", True)
    if kwargs.get("tokenizer") == "words":  # the LM's vocabulary grows by the word buckets
        kwargs["text"] = {"vocab_size": WordTokenizer.vocab_size + 1, **kwargs.get("text", {})}
    return _make(TINY_VISION, TINY_TEXT, 2, **kwargs)
