"""GR00T N1.5 checkpoint <-> U0 parameter names.

A GR00T N1.5 checkpoint folder (``model-0000X-of-0000N.safetensors`` + ``config.json`` + tokenizer files)
stores ``backbone.eagle_model.*`` (Eagle 2.5 VLM) and ``action_head.*`` (DiT, per-embodiment MLPs, VL
self-attention). U0 names its modules like GR00T, so the mapping is a prefix rename plus one nesting
difference (GR00T's ``TimestepEncoder`` wraps the diffusers embedding as ``timestep_embedder``).
"""

from __future__ import annotations

import os

import torch

from u0.backbones.eagle import GROOT_BACKBONE_PREFIXES, read_safetensors_folder, remap

# GR00T action-head prefix -> U0Policy attribute path (longest prefixes first).
GROOT_ACTION_PREFIXES = {
    "action_head.model.timestep_encoder.timestep_embedder.": "action_expert.model.timestep_encoder.",
    "action_head.state_encoder.": "state_encoder.",
    "action_head.": "action_expert.",
}


def _check_and_load(module: torch.nn.Module, state: dict[str, torch.Tensor], what: str, folder) -> None:
    own = module.state_dict()
    bad = [
        f"{k}: {tuple(v.shape)} vs {tuple(own[k].shape)}"
        for k, v in state.items()
        if k in own and own[k].shape != v.shape
    ]
    if bad:
        raise ValueError(f"{what} shape mismatch loading {folder}: {bad[:4]}")
    missing = [k for k in own if k not in state]
    if missing:
        raise KeyError(f"{len(missing)} {what} weights not found in {folder}, e.g. {missing[:5]}")
    module.load_state_dict({k: v for k, v in state.items() if k in own}, strict=False)


def load_groot_action_head(policy, folder: str | os.PathLike) -> None:
    """Load ``action_head.*`` of a local GR00T N1.5 checkpoint into ``policy.action_expert`` and
    ``policy.state_encoder``; raises on a missing or mis-shaped weight."""
    state = remap(read_safetensors_folder(folder), GROOT_ACTION_PREFIXES)
    for attr in ("action_expert", "state_encoder"):
        sub = {k[len(attr) + 1 :]: v for k, v in state.items() if k.startswith(attr + ".")}
        _check_and_load(getattr(policy, attr), sub, attr, folder)


def export_groot_state(policy) -> dict[str, torch.Tensor]:
    """The inverse mapping: a U0 policy's backbone + action weights under GR00T N1.5 names."""
    out: dict[str, torch.Tensor] = {}
    inverse_bb = {dst: src for src, dst in reversed(list(GROOT_BACKBONE_PREFIXES.items()))}
    for key, value in policy.backbone.state_dict().items():
        for dst, src in inverse_bb.items():
            if key.startswith(dst):
                out[src + key[len(dst) :]] = value
                break
    inverse_act = {dst: src for src, dst in GROOT_ACTION_PREFIXES.items()}
    for key, value in policy.state_dict().items():
        for dst, src in inverse_act.items():
            if key.startswith(dst):
                out[src + key[len(dst) :]] = value
                break
    return out
