"""CAP (convolution-attention perception) head: VL tokens -> 6-DoF target pose, an auxiliary loss that
pulls the VL features toward where the target is (paper Sec. III-C; REFERENCE §2 for the authors' sizes).

Conv1d stack over the token axis (BatchNorm, ReLU), features x padding mask; sigmoid attention from 1x1
convs; attention-weighted sum over valid tokens / number of valid tokens; MLP with dropout -> 6.
At backbone width 2048 the sizes are the authors' (1024, 512 | 256 | 256, 128); other widths scale.
"""

from __future__ import annotations

import torch
from torch import nn

from u0.registry import register


class CAPHead(nn.Module):
    def __init__(
        self,
        in_dim: int = 2048,
        out_dim: int = 6,
        conv_dims: tuple[int, ...] | None = None,
        att_dim: int | None = None,
        mlp_dims: tuple[int, ...] | None = None,
        kernel_size: int = 3,
        dropout: float = 0.2,
        weight: float = 1.0,
    ):
        super().__init__()
        conv_dims = tuple(conv_dims) if conv_dims else (in_dim // 2, in_dim // 4)
        att_dim = att_dim or in_dim // 8
        mlp_dims = tuple(mlp_dims) if mlp_dims else (in_dim // 8, in_dim // 16)
        self.weight = float(weight)
        layers: list[nn.Module] = []
        prev = in_dim
        for width in conv_dims:
            layers += [
                nn.Conv1d(prev, width, kernel_size, padding=kernel_size // 2),
                nn.BatchNorm1d(width),
                nn.ReLU(),
            ]
            prev = width
        self.conv = nn.Sequential(*layers)
        self.attention = nn.Sequential(
            nn.Conv1d(prev, att_dim, 1), nn.ReLU(), nn.Conv1d(att_dim, 1, 1), nn.Sigmoid()
        )
        mlp: list[nn.Module] = []
        for width in mlp_dims:
            mlp += [nn.Linear(prev, width), nn.ReLU(), nn.Dropout(dropout)]
            prev = width
        mlp.append(nn.Linear(prev, out_dim))
        self.mlp = nn.Sequential(*mlp)

    def forward(self, features: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """features (B, T, D), mask (B, T) bool -> (B, out_dim) normalised pose."""
        m = mask.to(features.dtype).unsqueeze(1)  # (B, 1, T)
        f = self.conv(features.transpose(1, 2) * m) * m  # (B, C, T)
        att = self.attention(f)  # (B, 1, T)
        pooled = (f * att * m).sum(-1) / m.sum(-1).clamp_min(1)
        return self.mlp(pooled)

    @staticmethod
    def loss(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
        """Masked MSE; ``valid`` (B,) marks samples that have a target."""
        err = ((pred - target) ** 2).mean(-1)
        if valid is None:
            return err.mean()
        valid = valid.to(err.dtype)
        return (err * valid).sum() / valid.sum().clamp_min(1)


@register("head", "cap")
def cap(**kwargs) -> CAPHead:
    return CAPHead(**kwargs)
