"""U0: a VLM backbone, the flow-matching DiT action expert and the CAP head, composed from registry parts.

``U0Config`` names one registered part per kind (``{"name": ..., **options}``); the policy wires their
widths together (backbone width -> DiT cross-attention and CAP input, DiT width -> state-encoder output).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from u0 import registry
from u0.policy_base import BasePolicy
from u0.processor import STATE_KEY, ObservationProcessor
from u0.sensors.normalizer import Normalizer
from u0.sensors.state_transform import (
    check_state_dims,
    hide_state_dims,
    pad_to,
    transform_state,
    transformed_dim,
)
from u0.tokenizer import LocalHFTokenizer

TOKENIZER_DIR = "tokenizer"


@dataclass
class U0Config:
    chunk_size: int = 16  # H
    n_action_steps: int = 16  # executed per chunk by select_action (chunk mode: all of it)
    num_inference_steps: int = 4  # K
    state_dim: int = 29
    action_dim: int = 13
    target_dim: int = 6
    max_state_dim: int = 64  # GR00T's padding
    max_action_dim: int = 32
    embodiment_id: int = 0
    state_transform: str = "sincos"
    target_key: str = "observation.target_pose"
    normalization: dict[str, str] = field(
        default_factory=lambda: {
            "observation.state": "identity",  # the authors transform the state with sin/cos instead
            "action": "min_max",
            "observation.target_pose": "min_max",
        }
    )
    backbone: dict[str, Any] = field(default_factory=lambda: {"name": "tiny"})
    sensor_encoder: dict[str, Any] = field(default_factory=lambda: {"name": "category_mlp"})
    action_expert: dict[str, Any] = field(default_factory=lambda: {"name": "flow_dit"})
    head: dict[str, Any] | None = field(default_factory=lambda: {"name": "cap"})
    # A local GR00T N1.5 folder whose action_head.* initialises the DiT and the embodiment MLPs (the
    # backbone reads its own part through backbone.checkpoint).
    action_head_checkpoint: str | None = None
    # State dims the policy never reads (0 after normalisation, a constant), e.g. [5..12]: the authors'
    # layout's pwm, the commands just sent. A small behaviour-cloning policy copies its last command from
    # the state instead of looking (the copycat / inertia problem), and in closed loop never stops a turn.
    hidden_state_dims: list[int] = field(default_factory=list)


def _split(part: Mapping[str, Any] | None, kind: str) -> tuple[str, dict[str, Any]]:
    if not part or "name" not in part:
        raise KeyError(f"policy config needs {kind}.name; registered {kind}s: {registry.available(kind)}")
    options = dict(part)
    return options.pop("name"), options


@registry.register("policy", "u0")
class U0Policy(BasePolicy):
    registry_name = "u0"
    config_class = U0Config
    control_mode = "chunk"

    def __init__(self, config: U0Config, normalizer: Normalizer):
        super().__init__(config, normalizer)
        name, opts = _split(config.backbone, "backbone")
        self.backbone = registry.build("backbone", name, **opts)
        name, opts = _split(config.action_expert, "action_expert")
        opts.setdefault("num_inference_steps", config.num_inference_steps)
        self.action_expert = registry.build(
            "action_expert",
            name,
            backbone_dim=self.backbone.hidden_size,
            action_dim=config.max_action_dim,
            horizon=config.chunk_size,
            **opts,
        )
        if transformed_dim(config.state_dim, config.state_transform) > config.max_state_dim:
            raise ValueError("transformed state exceeds max_state_dim")
        check_state_dims(config.hidden_state_dims, config.state_dim)
        name, opts = _split(config.sensor_encoder, "sensor_encoder")
        self.state_encoder = registry.build(
            "sensor_encoder",
            name,
            input_dim=config.max_state_dim,
            output_dim=self.action_expert.embed_dim,
            **opts,
        )
        self.cap = None
        if config.head:
            name, opts = _split(config.head, "head")
            self.cap = registry.build(
                "head", name, in_dim=self.backbone.hidden_size, out_dim=config.target_dim, **opts
            )
        self.processor = ObservationProcessor.for_backbone(self.backbone)
        if config.action_head_checkpoint:
            from u0.groot_weights import load_groot_action_head

            load_groot_action_head(self, config.action_head_checkpoint)

    # --- dataset contract -------------------------------------------------------------------------
    def dataset_features(self) -> list[str]:
        keys = ["observation.images.ego", "observation.images.wrist", STATE_KEY, self.action_key]
        if self.cap is not None:
            keys.append(self.config.target_key)
        return keys

    # --- shared encoding --------------------------------------------------------------------------
    def _embodiment(self, batch_size: int, device) -> torch.Tensor:
        return torch.full((batch_size,), self.config.embodiment_id, dtype=torch.long, device=device)

    def encode(self, batch: Mapping[str, Any]):
        """-> VL context (B, T, D), its mask, state token (B, 1, E), embodiment ids (B,)."""
        device = self.device
        inputs = self.processor(batch, device)
        out = self.backbone(inputs["pixel_values"], inputs["input_ids"], inputs["attention_mask"])
        context = self.action_expert.encode_context(out.features, out.mask)
        state = torch.as_tensor(batch[STATE_KEY], device=device).float()
        state = self.normalizer.normalize(STATE_KEY, state)
        state = hide_state_dims(state, self.config.hidden_state_dims, self.config.state_dim)
        state = transform_state(state, self.config.state_transform)
        state, _ = pad_to(state, self.config.max_state_dim)
        cat_ids = self._embodiment(state.shape[0], device)
        state_token = self.state_encoder(state.unsqueeze(1).to(context.dtype), cat_ids)
        return context, out.mask, state_token, cat_ids

    # --- training ---------------------------------------------------------------------------------
    def forward(self, batch: Mapping[str, Any]) -> tuple[torch.Tensor, dict[str, float]]:
        context, mask, state_token, cat_ids = self.encode(batch)
        actions = self.normalizer.normalize(
            self.action_key, batch[self.action_key].to(context.device).float()
        )
        actions, dim_mask = pad_to(actions, self.config.max_action_dim)
        valid = dim_mask.clone()
        if f"{self.action_key}_is_pad" in batch:
            valid &= ~batch[f"{self.action_key}_is_pad"].to(context.device)[..., None]
        action_loss = self.action_expert.loss(
            context, mask, state_token, actions.to(context.dtype), valid, cat_ids
        )
        logs = {"action_loss": float(action_loss.detach())}
        loss = action_loss
        if self.cap is not None:
            target = self.normalizer.normalize(
                self.config.target_key, batch[self.config.target_key].to(context.device).float()
            )
            cap_loss = self.cap.loss(self.cap(context, mask).float(), target)
            loss = loss + self.cap.weight * cap_loss
            logs["cap_loss"] = float(cap_loss.detach())
        logs["loss"] = float(loss.detach())
        return loss, logs

    # --- inference --------------------------------------------------------------------------------
    @torch.no_grad()
    def sample_actions(self, batch, generator=None, return_target: bool = False):
        context, mask, state_token, cat_ids = self.encode(batch)
        actions = self.action_expert.sample(context, mask, state_token, cat_ids, generator=generator)
        actions = actions[..., : self.config.action_dim]
        if return_target:
            target = self.cap(context, mask) if self.cap is not None else None
            return actions, target
        return actions

    @torch.no_grad()
    def predict(self, obs: Mapping[str, Any], seed: int | None = None) -> dict[str, Any]:
        """{"actions": (H, 13) env units, "target_pose": (6,) robot frame, or None without CAP}."""
        from u0.processor import to_batch

        was_training = self.training
        self.eval()
        try:
            gen = torch.Generator().manual_seed(seed) if seed is not None else None
            actions, target = self.sample_actions(to_batch(obs), generator=gen, return_target=True)
        finally:
            self.train(was_training)
        out = {"actions": self.normalizer.unnormalize(self.action_key, actions.float())[0].cpu().numpy()}
        out["target_pose"] = (
            None
            if target is None
            else self.normalizer.unnormalize(self.config.target_key, target.float())[0].cpu().numpy()
        )
        return out

    # --- checkpoint hooks ---------------------------------------------------------------------------
    def save_extra(self, folder: Path) -> None:
        tok = self.backbone.tokenizer
        if isinstance(tok, LocalHFTokenizer):
            tok._tok.save_pretrained(str(folder / TOKENIZER_DIR))

    @classmethod
    def config_for_loading(cls, config: U0Config, folder: Path) -> U0Config:
        """The checkpoint's own weights replace pretrained ones: do not read the GR00T folder again."""
        config = copy.deepcopy(config)
        config.action_head_checkpoint = None
        if config.backbone.get("checkpoint"):
            config.backbone["checkpoint"] = None
        if (folder / TOKENIZER_DIR).is_dir():
            config.backbone["tokenizer"] = str(folder / TOKENIZER_DIR)
        return config
