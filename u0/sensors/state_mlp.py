"""Per-embodiment MLPs (GR00T's CategorySpecificMLP): one weight set per embodiment id, picked by index,
so robots with different state/action layouts share one model without sharing their input layers."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from u0.registry import register


class CategorySpecificLinear(nn.Module):
    """``init_std=None`` draws W with std 1/sqrt(input_dim) (fan-in, like ``nn.Linear``), so a random-init
    model passes its inputs on at unit scale; GR00T's own init is ``init_std=0.02`` (it always starts from
    pretrained weights, where the init does not matter)."""

    def __init__(self, num_categories: int, input_dim: int, hidden_dim: int, init_std: float | None = None):
        super().__init__()
        self.num_categories = num_categories
        std = init_std if init_std is not None else input_dim**-0.5
        self.W = nn.Parameter(std * torch.randn(num_categories, input_dim, hidden_dim))
        self.b = nn.Parameter(torch.zeros(num_categories, hidden_dim))

    def forward(self, x: torch.Tensor, cat_ids: torch.Tensor) -> torch.Tensor:
        """x (B, T, in), cat_ids (B,) -> (B, T, out)."""
        if int(cat_ids.max()) >= self.num_categories or int(cat_ids.min()) < 0:
            raise IndexError(f"embodiment id out of range [0, {self.num_categories})")
        return torch.bmm(x, self.W[cat_ids]) + self.b[cat_ids].unsqueeze(1)


class CategorySpecificMLP(nn.Module):
    def __init__(self, num_categories: int, input_dim: int, hidden_dim: int, output_dim: int):
        super().__init__()
        self.layer1 = CategorySpecificLinear(num_categories, input_dim, hidden_dim)
        self.layer2 = CategorySpecificLinear(num_categories, hidden_dim, output_dim)

    def forward(self, x: torch.Tensor, cat_ids: torch.Tensor) -> torch.Tensor:
        return self.layer2(F.relu(self.layer1(x, cat_ids)), cat_ids)


@register("sensor_encoder", "category_mlp")
def category_mlp(
    input_dim: int, output_dim: int, hidden_dim: int = 1024, num_embodiments: int = 32
) -> CategorySpecificMLP:
    """State encoder: padded (sin/cos) state -> one token of the action expert's width."""
    return CategorySpecificMLP(num_embodiments, input_dim, hidden_dim, output_dim)
