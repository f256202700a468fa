"""Eagle 2.5 (GR00T N1.5's VLM) rebuilt from transformers' SigLIP and Qwen3 classes.

Images -> SigLIP -> pixel shuffle (x0.5: 2x2 neighbouring patches folded into channels, as Eagle does) ->
MLP connector -> LM width; the image tokens of every camera come first, then the instruction's tokens,
through the Qwen3 LM cut after ``select_layer`` layers (GR00T keeps 12 of 28). ``eagle2_5`` is the paper
size; ``tiny`` is the same code path with small random-init configs and few vision tokens (CPU).

Weights: ``checkpoint=<folder>`` loads a local GR00T N1.5 checkpoint (see ``load_groot_backbone``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import nn
from transformers import Qwen3Config, Qwen3Model, SiglipVisionConfig, SiglipVisionModel

from u0.backbones.base import Backbone, BackboneOutput
from u0.registry import register
from u0.tokenizer import make_tokenizer

# Published sizes: SigLIP so400m-patch14-224 and Qwen3-1.7B.
EAGLE_VISION = dict(
    hidden_size=1152,
    intermediate_size=4304,
    num_hidden_layers=27,
    num_attention_heads=16,
    image_size=224,
    patch_size=14,
    vision_use_head=False,
)
EAGLE_TEXT = dict(
    vocab_size=151936,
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
    vocab_size=259,  # ByteTokenizer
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


def pixel_shuffle(x: torch.Tensor, scale: float = 0.5) -> torch.Tensor:
    """(N, W, H, C) -> (N, W*s, H*s, C/s^2): Eagle/InternVL's token reduction (4x fewer for s = 0.5)."""
    n, w, h, c = x.shape
    x = x.reshape(n, w, int(h * scale), int(c / scale)).permute(0, 2, 1, 3)
    x = x.reshape(n, int(h * scale), int(w * scale), int(c / (scale * scale))).permute(0, 2, 1, 3)
    return x.contiguous()


@dataclass
class EagleBackboneConfig:
    vision: dict[str, Any] = field(default_factory=lambda: dict(EAGLE_VISION))
    text: dict[str, Any] = field(default_factory=lambda: dict(EAGLE_TEXT))
    select_layer: int = 12  # LM layers kept; features = output of this layer (after the final norm)
    downsample_ratio: float = 0.5
    num_cameras: int = 2
    max_text_tokens: int = 64
    checkpoint: str | None = None  # local GR00T N1.5 folder
    tokenizer: str | None = None  # None: the checkpoint's tokenizer (paper) or the byte tokenizer (tiny)
    tune_vision: bool = True
    tune_lm: bool = False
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
        shuffled = int(vision_cfg.hidden_size / cfg.downsample_ratio**2)
        self.mlp1 = nn.Sequential(
            nn.LayerNorm(shuffled),
            nn.Linear(shuffled, text_cfg.hidden_size),
            nn.GELU(),
            nn.Linear(text_cfg.hidden_size, text_cfg.hidden_size),
        )
        self.language_model = Qwen3Model(text_cfg)
        self.hidden_size = text_cfg.hidden_size
        self.image_size = vision_cfg.image_size
        self.num_cameras = cfg.num_cameras
        self.max_text_tokens = cfg.max_text_tokens
        side = vision_cfg.image_size // vision_cfg.patch_size
        self.tokens_per_image = int(side * cfg.downsample_ratio) ** 2
        tok_spec = cfg.tokenizer if cfg.tokenizer is not None else cfg.checkpoint
        self.tokenizer = make_tokenizer(tok_spec)
        if self.tokenizer.vocab_size > text_cfg.vocab_size:
            raise ValueError(
                f"tokenizer has {self.tokenizer.vocab_size} ids but the LM vocab is {text_cfg.vocab_size}"
            )
        if cfg.checkpoint:
            load_groot_backbone(self, cfg.checkpoint)
        self.set_trainable(cfg.tune_vision, cfg.tune_lm)

    def vision_modules(self) -> list[nn.Module]:
        return [self.vision_model]

    def language_modules(self) -> list[nn.Module]:
        return [self.language_model]

    def encode_images(self, pixel_values: torch.Tensor) -> torch.Tensor:
        """(B, N, 3, S, S) -> (B, N * tokens_per_image, D)."""
        b, n = pixel_values.shape[:2]
        flat = pixel_values.flatten(0, 1).to(self.vision_model.dtype)
        vit = self.vision_model(pixel_values=flat).last_hidden_state  # (B*N, P, C)
        side = int(vit.shape[1] ** 0.5)
        vit = vit.reshape(vit.shape[0], side, side, -1)
        vit = pixel_shuffle(vit, self.cfg.downsample_ratio).flatten(1, 2)
        return self.mlp1(vit).reshape(b, n * vit.shape[1], -1)

    def forward(self, pixel_values, input_ids, attention_mask) -> BackboneOutput:
        image_tokens = self.encode_images(pixel_values)
        text_tokens = self.language_model.get_input_embeddings()(input_ids)
        embeds = torch.cat([image_tokens, text_tokens.to(image_tokens.dtype)], dim=1)
        mask = torch.cat(
            [
                torch.ones(image_tokens.shape[:2], dtype=torch.bool, device=embeds.device),
                attention_mask.bool(),
            ],
            dim=1,
        )
        out = self.language_model(inputs_embeds=embeds, attention_mask=mask.long())
        return BackboneOutput(features=out.last_hidden_state, mask=mask)


# ---- GR00T N1.5 checkpoint loading ---------------------------------------------------------------
# Key prefixes in GR00T N1.5's model-*.safetensors -> this module's names.
# (transformers 5's SiglipVisionModel has no inner ``vision_model``; older exports nest it once more.)
GROOT_BACKBONE_PREFIXES = {
    "backbone.eagle_model.vision_model.vision_model.": "vision_model.",
    "backbone.eagle_model.vision_model.": "vision_model.",
    "backbone.eagle_model.mlp1.": "mlp1.",
    "backbone.eagle_model.language_model.model.": "language_model.",
}


def read_safetensors_folder(folder: str | os.PathLike) -> dict[str, torch.Tensor]:
    """All tensors of every ``*.safetensors`` file in ``folder``."""
    from safetensors.torch import load_file

    files = sorted(f for f in os.listdir(folder) if f.endswith(".safetensors"))
    if not files:
        raise FileNotFoundError(f"no *.safetensors in {folder!s} (expected a GR00T N1.5 checkpoint folder)")
    tensors: dict[str, torch.Tensor] = {}
    for f in files:
        tensors.update(load_file(os.path.join(folder, f)))
    return tensors


def remap(tensors: dict[str, torch.Tensor], prefixes: dict[str, str]) -> dict[str, torch.Tensor]:
    out = {}
    for key, value in tensors.items():
        for src, dst in prefixes.items():  # first (longest) matching prefix wins
            if key.startswith(src):
                out[dst + key[len(src) :]] = value
                break
    return out


def load_groot_backbone(backbone: EagleBackbone, folder: str | os.PathLike) -> None:
    """Load the VLM part of a local GR00T N1.5 checkpoint; LM layers past ``select_layer`` are dropped.

    Raises when a backbone weight is missing or has the wrong shape (a silent partial load would train a
    random VLM without anyone noticing).
    """
    state = remap(read_safetensors_folder(folder), GROOT_BACKBONE_PREFIXES)
    keep = backbone.cfg.select_layer
    state = {
        k: v
        for k, v in state.items()
        if not (k.startswith("language_model.layers.") and int(k.split(".")[2]) >= keep)
    }
    own = backbone.state_dict()
    bad = [k for k, v in state.items() if k in own and own[k].shape != v.shape]
    if bad:
        raise ValueError(f"shape mismatch loading {folder}: {bad[:5]} ...")
    missing, _unexpected = backbone.load_state_dict(state, strict=False)
    if missing:
        raise KeyError(f"{len(missing)} backbone weights not found in {folder}, e.g. {missing[:5]}")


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
    """Same code path as ``eagle2_5``, random init, 128-d, 4 vision tokens per camera: fits a CPU."""
    kwargs.setdefault("tune_lm", True)
    kwargs.setdefault("max_text_tokens", 48)
    return _make(TINY_VISION, TINY_TEXT, 2, **kwargs)
