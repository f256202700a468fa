"""A generic adapter for Hugging Face VLMs built as vision tower + connector + text model (Idefics3 /
SmolVLM classes in transformers): proves that any such VLM plugs into U0 through the registry.

The adapter uses the three sub-modules directly (image tokens first, then text), rather than the model's
own ``<image>`` token merging, so it needs no processor files and behaves like the Eagle backbone.
"""

from __future__ import annotations

from typing import Any

import torch

from u0.backbones.base import Backbone, BackboneOutput
from u0.registry import register
from u0.tokenizer import make_tokenizer

_TINY_SMOLVLM = dict(
    vision_config=dict(
        hidden_size=64,
        intermediate_size=128,
        num_hidden_layers=2,
        num_attention_heads=4,
        image_size=64,
        patch_size=16,
    ),
    text_config=dict(
        model_type="llama",
        vocab_size=259,
        hidden_size=128,
        intermediate_size=256,
        num_hidden_layers=2,
        num_attention_heads=4,
        num_key_value_heads=2,
        max_position_embeddings=512,
    ),
    scale_factor=2,
)


class HFVLMBackbone(Backbone):
    """Wraps a transformers ``SmolVLMModel``/``Idefics3Model``; features = the text model's last layer."""

    def __init__(
        self,
        model_class: str = "SmolVLMModel",
        config: dict[str, Any] | None = None,
        checkpoint: str | None = None,
        num_cameras: int = 2,
        max_text_tokens: int = 48,
        tokenizer: str | None = None,
        tune_vision: bool = True,
        tune_lm: bool = True,
    ):
        super().__init__()
        import transformers

        valid = ("SmolVLMModel", "Idefics3Model")
        if model_class not in valid:
            raise KeyError(f"unknown HF VLM class {model_class!r}; supported: {', '.join(valid)}")
        model_cls = getattr(transformers, model_class)
        config_cls = getattr(transformers, model_class.replace("Model", "Config"))
        if checkpoint:  # a local Hugging Face folder (config.json + safetensors); never the hub
            self.model = model_cls.from_pretrained(
                checkpoint, local_files_only=True, attn_implementation="sdpa"
            )
            cfg = self.model.config
        else:
            cfg = config_cls(**(config or _TINY_SMOLVLM))
            cfg._attn_implementation = "sdpa"
            self.model = model_cls(cfg)
        self.hidden_size = cfg.text_config.hidden_size
        self.image_size = cfg.vision_config.image_size
        self.num_cameras = num_cameras
        self.max_text_tokens = max_text_tokens
        self.tokenizer = make_tokenizer(tokenizer if tokenizer is not None else checkpoint)
        vocab = cfg.text_config.vocab_size
        if self.tokenizer.vocab_size > vocab:
            raise ValueError(
                f"tokenizer {tokenizer or checkpoint or 'byte'!r} needs {self.tokenizer.vocab_size} ids but "
                f"the LM vocab is {vocab}; pick a tokenizer that fits (e.g. tokenizer: byte)"
            )
        self.set_trainable(tune_vision, tune_lm)

    def vision_modules(self):
        return [self.model.vision_model]

    def language_modules(self):
        return [self.model.text_model]

    def forward(self, pixel_values, input_ids, attention_mask) -> BackboneOutput:
        b, n = pixel_values.shape[:2]
        vit = self.model.vision_model(pixel_values=pixel_values.flatten(0, 1)).last_hidden_state
        image_tokens = self.model.connector(vit).reshape(b, -1, self.hidden_size)
        text_tokens = self.model.text_model.get_input_embeddings()(input_ids)
        embeds = torch.cat([image_tokens, text_tokens], dim=1)
        mask = torch.cat(
            [
                torch.ones(image_tokens.shape[:2], dtype=torch.bool, device=embeds.device),
                attention_mask.bool(),
            ],
            dim=1,
        )
        out = self.model.text_model(inputs_embeds=embeds, attention_mask=mask.long())
        return BackboneOutput(features=out.last_hidden_state, mask=mask)


@register("backbone", "smolvlm_tiny")
def smolvlm_tiny(**kwargs) -> HFVLMBackbone:
    """A random-init tiny SmolVLM (transformers classes) behind the same backbone interface."""
    return HFVLMBackbone(**kwargs)
