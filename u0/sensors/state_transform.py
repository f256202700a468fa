"""State transforms applied before the state encoder."""

from __future__ import annotations

import torch

STATE_TRANSFORMS = ("sincos", "identity")


def transform_state(state: torch.Tensor, kind: str) -> torch.Tensor:
    """``sincos``: [sin(s), cos(s)] (29 -> 58), the authors' choice instead of normalising the state;
    bounded, and smooth for the angles it mostly holds."""
    if kind == "sincos":
        return torch.cat([torch.sin(state), torch.cos(state)], dim=-1)
    if kind == "identity":
        return state
    raise KeyError(f"unknown state transform {kind!r}; valid: {', '.join(STATE_TRANSFORMS)}")


def transformed_dim(dim: int, kind: str) -> int:
    transform_state(torch.zeros(1), kind)  # validates the name
    return 2 * dim if kind == "sincos" else dim


def pad_to(x: torch.Tensor, size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Zero-pad the last dim to ``size`` (GR00T pads state to 64, action to 32) and return a mask."""
    d = x.shape[-1]
    if d > size:
        raise ValueError(f"feature of {d} dims exceeds the padded size {size}; raise max_state/action_dim")
    mask = torch.zeros(*x.shape[:-1], size, dtype=torch.bool, device=x.device)
    mask[..., :d] = True
    if d == size:
        return x, mask
    return torch.nn.functional.pad(x, (0, size - d)), mask


def check_state_dims(dims, state_dim: int) -> None:
    """Raise on a ``hidden_state_dims`` entry outside the state (checked when the policy is built)."""
    bad = [d for d in dims if not 0 <= int(d) < state_dim]
    if bad:
        raise ValueError(f"hidden_state_dims {bad} outside the state's 0..{state_dim - 1}")


def hide_state_dims(state: torch.Tensor, dims, state_dim: int) -> torch.Tensor:
    """``state`` (normalised, ``(..., state_dim)``) with ``dims`` set to 0, a constant the policy cannot
    read anything from (``hidden_state_dims`` of U0 and pi0.5)."""
    if not dims:
        return state
    check_state_dims(dims, state_dim)
    state = state.clone()
    state[..., [int(d) for d in dims]] = 0.0
    return state
