"""The backbone interface every VLM adapter implements (U0 and the baselines share it)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass
class BackboneOutput:
    features: torch.Tensor  # (B, T, D) token features
    mask: torch.Tensor  # (B, T) bool, True = a real token (not padding)


class Backbone(nn.Module):
    """Images + instruction -> token features and a padding mask.

    Subclasses set ``hidden_size`` (D), ``image_size`` (square side the processor resizes to),
    ``image_mean``/``image_std`` (per-channel, applied to [0, 1] pixels), ``num_cameras`` and a
    ``tokenizer`` (callable ``(texts, max_length) -> (ids, mask)``), and implement :meth:`forward`.
    """

    hidden_size: int
    image_size: int
    image_mean: tuple[float, float, float] = (0.5, 0.5, 0.5)
    image_std: tuple[float, float, float] = (0.5, 0.5, 0.5)
    num_cameras: int = 2
    max_text_tokens: int = 64

    def tokenize(self, texts: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
        return self.tokenizer(texts, self.max_text_tokens)

    def forward(
        self, pixel_values: torch.Tensor, input_ids: torch.Tensor, attention_mask: torch.Tensor
    ) -> BackboneOutput:
        """``pixel_values`` (B, N_cam, 3, S, S) already normalised; ids/mask (B, L)."""
        raise NotImplementedError

    # --- freezing (a recipe option) -------------------------------------------------------------
    def vision_modules(self) -> list[nn.Module]:
        return []

    def language_modules(self) -> list[nn.Module]:
        return []

    def set_trainable(self, tune_vision: bool = True, tune_lm: bool = True) -> None:
        """Freeze the vision tower and/or the LM (the connector stays trainable, as in GR00T)."""
        for module, tune in [(m, tune_vision) for m in self.vision_modules()] + [
            (m, tune_lm) for m in self.language_modules()
        ]:
            module.requires_grad_(tune)
