"""pi0.5 rebuilt on transformers' SigLIP and Gemma modules, with the two-transformer shared attention
written out explicitly.

Prefix = image tokens of every camera + ``Task: ..., State: <256-bin ints>;\\nAction: `` through the VLM
(PaliGemma: SigLIP tower -> linear projector -> Gemma). Suffix = the H noisy actions through the action
expert (smaller Gemma whose RMSNorms are adaptive: scale, shift and a residual gate from the flow time).
Each layer ``l`` runs one attention over ``[prefix K/V from VLM layer l, suffix K/V from expert layer l]``
under the block mask: the prefix attends bidirectionally to itself only, the suffix attends to the prefix
and (bidirectionally) to itself. Since the prefix never sees the suffix, its K/V are computed once per
observation and reused across the 10 denoising steps.

Flow matching in openpi's convention: tau = 1 is noise, ``x_tau = tau eps + (1 - tau) A``, the expert
predicts ``eps - A``, inference integrates ``dx = v dtau`` from tau = 1 to 0 in 10 Euler steps.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn
from transformers import GemmaConfig, GemmaModel, SiglipVisionConfig, SiglipVisionModel
from transformers.models.gemma.modeling_gemma import GemmaAttention, GemmaMLP, apply_rotary_pos_emb

from baselines.common import (
    check_options,
    config_without_weights,
    count_parameters,
    load_safetensors_into,
    positions_from_mask,
    save_tokenizer,
    split_part,
)
from baselines.pi05.configuration_pi05 import (
    GEMMA_EXPERT_TINY,
    GEMMA_TINY,
    SIGLIP_TINY,
    GemmaExpertConfig,
    PaliGemmaConfig,
    Pi05Config,
)
from baselines.pi05.processor_pi05 import build_prompts, discretize_state
from u0 import registry
from u0.backbones.base import Backbone, BackboneOutput
from u0.policy_base import BasePolicy
from u0.processor import STATE_KEY, camera_slots, prepare_images
from u0.sensors.normalizer import Normalizer
from u0.sensors.state_transform import check_state_dims, hide_state_dims
from u0.tokenizer import make_tokenizer
from u0.weights import Ignore, match_state, read_safetensors_folder, rename

# HF PaliGemma checkpoints (transformers 4.x and 5.x layouts) -> this module's names (transformers 5's
# SiglipVisionModel has no inner ``vision_model``). The first matching prefix wins.
PALIGEMMA_PREFIXES = {
    "vision_tower.vision_model.": "vision_tower.",
    "model.vision_tower.vision_model.": "vision_tower.",
    "model.vision_tower.": "vision_tower.",
    "multi_modal_projector.": "multi_modal_projector.",
    "model.multi_modal_projector.": "multi_modal_projector.",
    "language_model.model.": "language_model.",
    "model.language_model.": "language_model.",
}
PALIGEMMA_IGNORE = [Ignore(r"(model\.)?(language_model\.)?lm_head\.weight", "LM head (tied; no text logits)")]

# lerobot's pi05 checkpoints (PI05Policy.state_dict(): ``model.`` + PI05Pytorch's names) -> Pi05Policy.
PI05_PREFIXES = {
    "paligemma_with_expert.paligemma.model.vision_tower.": "vlm.vision_tower.",
    "paligemma_with_expert.paligemma.model.multi_modal_projector.": "vlm.multi_modal_projector.",
    "paligemma_with_expert.paligemma.model.language_model.": "vlm.language_model.",
    "paligemma_with_expert.gemma_expert.model.": "expert.",
    "action_in_proj.": "expert.action_in_proj.",
    "action_out_proj.": "expert.action_out_proj.",
    "time_mlp_in.": "expert.time_mlp_in.",
    "time_mlp_out.": "expert.time_mlp_out.",
}
PI05_IGNORE = [
    Ignore(r"(model\.)?paligemma_with_expert\.paligemma\.lm_head\.weight", "PaliGemma's LM head (no logits)"),
    Ignore(
        r"(model\.)?paligemma_with_expert\.gemma_expert\.lm_head\.weight", "the expert's LM head (unused)"
    ),
]
_EMBED = "paligemma_with_expert.paligemma.model.language_model.embed_tokens.weight"
_LM_HEAD = "paligemma_with_expert.paligemma.lm_head.weight"


def pi05_release_state(release: Mapping[str, torch.Tensor], policy: nn.Module, source) -> dict:
    """Pi05Policy weights from a lerobot pi05 state dict (with or without the ``model.`` prefix); raises
    on a missing, extra or mis-shaped key. Gemma ties embed_tokens to lm_head, and a safetensors file may
    keep only one name of a tied pair: the embedding is then read from the head."""
    state = {k.removeprefix("model."): v for k, v in release.items()}
    if _EMBED not in state and _LM_HEAD in state:
        state[_EMBED] = state[_LM_HEAD]
    renamed, unmatched = rename(state, PI05_PREFIXES, PI05_IGNORE)
    match_state(policy.state_dict(), renamed, "pi0.5 (lerobot pi05 layout)", source, unmatched)
    return renamed


# --- masks -------------------------------------------------------------------------------------------
def block_attention_mask(valid: torch.Tensor, block_start: torch.Tensor) -> torch.Tensor:
    """openpi's ``make_attn_mask``: token ``i`` may attend to ``j`` iff ``j``'s block is not after ``i``'s
    and both are real. ``valid`` (B, T) bool; ``block_start`` (B, T) or (T,) bool, True where a new block
    begins. Returns (B, T, T) bool."""
    block = torch.cumsum(block_start.long().expand_as(valid), dim=1)
    allowed = block[:, None, :] <= block[:, :, None]
    return allowed & valid[:, None, :] & valid[:, :, None]


def additive(mask: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """(B, Q, K) bool -> (B, 1, Q, K) additive (large negative, not -inf, as openpi: never NaN)."""
    return torch.zeros(mask.shape, dtype=dtype, device=mask.device).masked_fill(
        ~mask, torch.finfo(dtype).min
    )[:, None]


# --- the expert's adaptive RMSNorm --------------------------------------------------------------------
class AdaRMSNorm(nn.Module):
    """RMSNorm whose scale/shift/gate come from a conditioning vector (zero-init: starts as a plain norm
    with a closed residual gate, adaLN-zero style)."""

    def __init__(self, dim: int, cond_dim: int, eps: float = 1e-6):
        super().__init__()
        self.eps = eps
        self.dense = nn.Linear(cond_dim, 3 * dim)
        nn.init.zeros_(self.dense.weight)
        nn.init.zeros_(self.dense.bias)

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        xf = x.float()
        normed = xf * torch.rsqrt(xf.pow(2).mean(-1, keepdim=True) + self.eps)
        scale, shift, gate = self.dense(cond).float()[:, None].chunk(3, dim=-1)
        return (normed * (1 + scale) + shift).to(x.dtype), gate.to(x.dtype)


class ExpertLayer(nn.Module):
    """One Gemma decoder layer of the expert (transformers' attention projections and MLP, adaRMS norms)."""

    def __init__(self, cfg: GemmaConfig, layer_idx: int):
        super().__init__()
        self.self_attn = GemmaAttention(cfg, layer_idx)
        self.mlp = GemmaMLP(cfg)
        self.input_layernorm = AdaRMSNorm(cfg.hidden_size, cfg.hidden_size, cfg.rms_norm_eps)
        self.post_attention_layernorm = AdaRMSNorm(cfg.hidden_size, cfg.hidden_size, cfg.rms_norm_eps)


def sincos_time(t: torch.Tensor, dim: int, min_period: float, max_period: float) -> torch.Tensor:
    """openpi's ``posemb_sincos``: (B,) time -> (B, dim)."""
    fraction = torch.linspace(0.0, 1.0, dim // 2, device=t.device, dtype=torch.float64)
    period = min_period * (max_period / min_period) ** fraction
    angle = t.double()[:, None] * (2 * math.pi / period)[None]
    return torch.cat([torch.sin(angle), torch.cos(angle)], dim=-1).float()


class GemmaActionExpert(nn.Module):
    """Noisy actions -> suffix tokens; time -> the adaRMS condition; expert hidden states -> velocity."""

    def __init__(self, cfg: GemmaExpertConfig):
        super().__init__()
        self.cfg = cfg
        self.gemma_config = GemmaConfig(
            **{"vocab_size": 1, "pad_token_id": None, "bos_token_id": None, "eos_token_id": None, **cfg.gemma}
        )
        self.gemma_config._attn_implementation = "sdpa"
        width = self.gemma_config.hidden_size
        self.width = width
        self.layers = nn.ModuleList(
            ExpertLayer(self.gemma_config, i) for i in range(self.gemma_config.num_hidden_layers)
        )
        self.norm = AdaRMSNorm(width, width, self.gemma_config.rms_norm_eps)
        self.action_in_proj = nn.Linear(cfg.action_dim, width)
        self.action_out_proj = nn.Linear(width, cfg.action_dim)
        self.time_mlp_in = nn.Linear(width, width)
        self.time_mlp_out = nn.Linear(width, width)
        std = 0.02  # Gemma's initializer_range for the transformer weights
        for layer in self.layers:
            for m in list(layer.self_attn.modules()) + list(layer.mlp.modules()):
                if isinstance(m, nn.Linear):
                    nn.init.normal_(m.weight, std=std)
                    if m.bias is not None:
                        nn.init.zeros_(m.bias)

    def time_condition(self, tau: torch.Tensor) -> torch.Tensor:
        emb = sincos_time(tau, self.width, self.cfg.min_period, self.cfg.max_period).to(
            self.action_in_proj.weight.dtype
        )
        return F.silu(self.time_mlp_out(F.silu(self.time_mlp_in(emb))))


@dataclass
class LayerKV:
    key: torch.Tensor  # (B, kv_heads, T, head_dim), after RoPE
    value: torch.Tensor


def _qkv(attn: GemmaAttention, h: torch.Tensor, cos, sin):
    b, t, _ = h.shape
    hd = attn.head_dim
    q = attn.q_proj(h).view(b, t, -1, hd).transpose(1, 2)
    k = attn.k_proj(h).view(b, t, -1, hd).transpose(1, 2)
    v = attn.v_proj(h).view(b, t, -1, hd).transpose(1, 2)
    q, k = apply_rotary_pos_emb(q, k, cos, sin)
    return q, k, v


def _attend(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """SDPA with grouped K/V heads; (B, H, Q, hd) -> (B, Q, H * hd)."""
    rep = q.shape[1] // k.shape[1]
    if rep > 1:
        k, v = k.repeat_interleave(rep, dim=1), v.repeat_interleave(rep, dim=1)
    out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
    return out.transpose(1, 2).flatten(2)


class PaliGemmaBackbone(Backbone):
    """SigLIP tower -> linear projector -> Gemma; the prefix side of pi0.5 (and a plain Backbone)."""

    def __init__(self, cfg: PaliGemmaConfig):
        super().__init__()
        self.cfg = cfg
        vision_cfg = SiglipVisionConfig(**cfg.vision)
        text_cfg = GemmaConfig(**cfg.text)
        vision_cfg._attn_implementation = text_cfg._attn_implementation = "sdpa"
        self.vision_tower = SiglipVisionModel(vision_cfg)
        self.multi_modal_projector = nn.Module()
        self.multi_modal_projector.linear = nn.Linear(vision_cfg.hidden_size, text_cfg.hidden_size)
        self.language_model = GemmaModel(text_cfg)
        self.text_config = text_cfg
        self.hidden_size = text_cfg.hidden_size
        self.image_size = vision_cfg.image_size
        self.num_cameras = cfg.num_cameras
        self.max_text_tokens = cfg.max_text_tokens
        self.tokens_per_image = (vision_cfg.image_size // vision_cfg.patch_size) ** 2
        self.tokenizer = make_tokenizer(cfg.tokenizer if cfg.tokenizer is not None else cfg.checkpoint)
        if self.tokenizer.vocab_size > text_cfg.vocab_size:
            raise ValueError(
                f"tokenizer has {self.tokenizer.vocab_size} ids but Gemma's vocab is {text_cfg.vocab_size}"
            )
        if cfg.checkpoint:
            load_safetensors_into(
                self, cfg.checkpoint, PALIGEMMA_PREFIXES, PALIGEMMA_IGNORE, "PaliGemma (HF layout)"
            )
        self.set_trainable(cfg.tune_vision, cfg.tune_lm)

    def vision_modules(self) -> list[nn.Module]:
        return [self.vision_tower]

    def language_modules(self) -> list[nn.Module]:
        return [self.language_model]

    def embed_prefix(self, pixel_values, input_ids, attention_mask) -> tuple[torch.Tensor, torch.Tensor]:
        b, n = pixel_values.shape[:2]
        flat = pixel_values.flatten(0, 1).to(self.vision_tower.dtype)
        vit = self.vision_tower(pixel_values=flat).last_hidden_state
        image = self.multi_modal_projector.linear(vit).reshape(b, n * vit.shape[1], -1)
        text = self.language_model.embed_tokens(input_ids).to(image.dtype)  # x sqrt(width) inside (Gemma)
        ones = torch.ones(image.shape[:2], dtype=torch.bool, device=image.device)
        return torch.cat([image, text], 1), torch.cat([ones, attention_mask.bool()], 1)

    def forward(self, pixel_values, input_ids, attention_mask) -> BackboneOutput:
        """Prefix-only features (bidirectional over images + text), after the final norm."""
        embeds, mask = self.embed_prefix(pixel_values, input_ids, attention_mask)
        hidden, _ = joint_forward(self, None, embeds, mask, None, None)
        return BackboneOutput(features=self.language_model.norm(hidden), mask=mask)


def _check_pair(vlm: PaliGemmaBackbone, expert: GemmaActionExpert | None) -> None:
    if expert is None:
        return
    a, b = vlm.text_config, expert.gemma_config
    pairs = {
        "num_hidden_layers": (a.num_hidden_layers, b.num_hidden_layers),
        "num_attention_heads": (a.num_attention_heads, b.num_attention_heads),
        "num_key_value_heads": (a.num_key_value_heads, b.num_key_value_heads),
        "head_dim": (a.head_dim, b.head_dim),
    }
    bad = {k: v for k, v in pairs.items() if v[0] != v[1]}
    if bad:
        raise ValueError(f"the VLM and the action expert must share their attention geometry; differ: {bad}")


def joint_forward(
    vlm: PaliGemmaBackbone,
    expert: GemmaActionExpert | None,
    prefix: torch.Tensor | None,
    prefix_mask: torch.Tensor,
    suffix: torch.Tensor | None,
    cond: torch.Tensor | None,
    prefix_kv: list[LayerKV] | None = None,
    return_kv: bool = False,
):
    """The layer loop of the two transformers.

    * ``prefix`` given, ``suffix`` None: the VLM alone over the prefix (builds the KV cache).
    * both given: one attention per layer over [prefix; suffix] under the block mask (training).
    * ``prefix`` None, ``prefix_kv`` given: the suffix alone over the cached prefix K/V (denoising).

    Returns (prefix hidden or None, suffix hidden or None) and, with ``return_kv``, the prefix K/V.
    """
    lm = vlm.language_model
    ref = prefix if prefix is not None else suffix
    b, dtype, device = ref.shape[0], ref.dtype, ref.device
    p_len = prefix_mask.shape[1]
    s_len = suffix.shape[1] if suffix is not None else 0
    p_pos = positions_from_mask(prefix_mask)
    s_valid = torch.ones(b, s_len, dtype=torch.bool, device=device)
    s_pos = prefix_mask.long().sum(1, keepdim=True) + torch.arange(s_len, device=device)[None]
    valid = torch.cat([prefix_mask.bool(), s_valid], 1)
    starts = torch.zeros(p_len + s_len, dtype=torch.bool, device=device)
    if s_len:
        starts[p_len] = True  # the action chunk is one block after the prefix block
    allowed = block_attention_mask(valid, starts)
    # a pad query may see only itself: its (unused) output then depends on nothing else either
    allowed |= torch.eye(p_len + s_len, dtype=torch.bool, device=device)[None] & ~valid[:, :, None]
    mask = additive(allowed, dtype)  # (B, 1, P + S, P + S)
    cos_p, sin_p = lm.rotary_emb(ref, p_pos)
    cos_s, sin_s = lm.rotary_emb(ref, s_pos) if s_len else (None, None)
    kv_out: list[LayerKV] = []
    h_p, h_s = prefix, suffix
    for i, vlayer in enumerate(lm.layers):
        qs, ks, vs = [], [], []
        if h_p is not None:
            q, k, v = _qkv(vlayer.self_attn, vlayer.input_layernorm(h_p), cos_p, sin_p)
            qs.append(q), ks.append(k), vs.append(v)
            if return_kv:
                kv_out.append(LayerKV(k, v))
        elif prefix_kv is not None:
            ks.append(prefix_kv[i].key), vs.append(prefix_kv[i].value)
        if h_s is not None:
            elayer = expert.layers[i]
            normed, gate_attn = elayer.input_layernorm(h_s, cond)
            q, k, v = _qkv(elayer.self_attn, normed, cos_s, sin_s)
            qs.append(q), ks.append(k), vs.append(v)
        rows = slice(0 if h_p is not None else p_len, p_len + s_len)
        out = _attend(torch.cat(qs, 2), torch.cat(ks, 2), torch.cat(vs, 2), mask[:, :, rows])
        if h_p is not None:
            h_p = h_p + vlayer.self_attn.o_proj(out[:, :p_len])
            h_p = h_p + vlayer.mlp(vlayer.post_attention_layernorm(h_p))
        if h_s is not None:
            h_s = h_s + gate_attn * elayer.self_attn.o_proj(out[:, -s_len:])
            normed, gate_mlp = elayer.post_attention_layernorm(h_s, cond)
            h_s = h_s + gate_mlp * elayer.mlp(normed)
    return (h_p, h_s, kv_out) if return_kv else (h_p, h_s)


def _make_paligemma(defaults: Mapping[str, Any], **kwargs) -> PaliGemmaBackbone:
    check_options(PaliGemmaConfig, kwargs, "paligemma backbone")
    vision = {**defaults.get("vision", {}), **kwargs.pop("vision", {})}
    text = {**defaults.get("text", {}), **kwargs.pop("text", {})}
    rest = {k: v for k, v in defaults.items() if k not in ("vision", "text")}
    return PaliGemmaBackbone(PaliGemmaConfig(**{**rest, **kwargs}, vision=vision, text=text))


@registry.register("backbone", "paligemma")
def paligemma(**kwargs) -> PaliGemmaBackbone:
    """PaliGemma at the published sizes (SigLIP so400m/14 at 224 px + Gemma 2B)."""
    return _make_paligemma(PaliGemmaConfig().__dict__, **kwargs)


@registry.register("backbone", "paligemma_tiny")
def paligemma_tiny(**kwargs) -> PaliGemmaBackbone:
    """u0_tiny's widths: 64-d 2-layer SigLIP at 64 px / patch 16, 128-d 2-layer Gemma, byte vocab."""
    defaults = dict(vision=dict(SIGLIP_TINY), text=dict(GEMMA_TINY), max_text_tokens=256, tune_lm=True)
    return _make_paligemma(defaults, **kwargs)


def _make_expert(default_gemma: Mapping[str, Any], **kwargs) -> GemmaActionExpert:
    check_options(GemmaExpertConfig, kwargs, "gemma expert")
    gemma = {**default_gemma, **kwargs.pop("gemma", {})}
    return GemmaActionExpert(GemmaExpertConfig(gemma=gemma, **kwargs))


@registry.register("action_expert", "gemma_expert")
def gemma_expert(**kwargs) -> GemmaActionExpert:
    """pi0.5's Gemma 300M action expert (width 1024, 18 layers) with adaRMS time conditioning."""
    from baselines.pi05.configuration_pi05 import GEMMA_300M

    return _make_expert(GEMMA_300M, **kwargs)


@registry.register("action_expert", "gemma_expert_tiny")
def gemma_expert_tiny(**kwargs) -> GemmaActionExpert:
    return _make_expert(GEMMA_EXPERT_TINY, **kwargs)


@registry.register("policy", "pi05")
class Pi05Policy(BasePolicy):
    registry_name = "pi05"
    config_class = Pi05Config
    control_mode = "receding"  # infer at 10 Hz, execute the first action (REFERENCE §1)

    def __init__(self, config: Pi05Config, normalizer: Normalizer):
        super().__init__(config, normalizer)
        check_state_dims(config.hidden_state_dims, config.state_dim)
        name, opts = split_part(config.backbone, "backbone")
        self.vlm: PaliGemmaBackbone = registry.build("backbone", name, **opts)
        name, opts = split_part(config.action_expert, "action_expert")
        if config.max_action_dim < config.action_dim:
            raise ValueError(f"max_action_dim {config.max_action_dim} < action_dim {config.action_dim}")
        opts.setdefault("action_dim", config.max_action_dim)  # padded, as openpi / lerobot
        self.expert: GemmaActionExpert = registry.build("action_expert", name, **opts)
        if not isinstance(self.vlm, PaliGemmaBackbone) or not isinstance(self.expert, GemmaActionExpert):
            raise TypeError(
                "pi05 needs a paligemma* backbone and a gemma_expert* action expert (shared attention)"
            )
        _check_pair(self.vlm, self.expert)
        # The suffix reads the prefix only through each layer's K/V, so the VLM's last-layer output path
        # (o_proj, MLP, post-attention norm) and its final norm never get a gradient in training; frozen,
        # no family has a trainable parameter without one (which stops DDP).
        last = self.vlm.language_model.layers[-1]
        for module in (last.self_attn.o_proj, last.mlp, last.post_attention_layernorm):
            module.requires_grad_(False)
        self.vlm.language_model.norm.requires_grad_(False)
        if config.checkpoint:
            state = pi05_release_state(
                read_safetensors_folder(config.checkpoint, "lerobot pi05"), self, config.checkpoint
            )
            self.load_state_dict(state, strict=True)

    def dataset_features(self) -> list[str]:
        return ["observation.images.ego", "observation.images.wrist", STATE_KEY, self.action_key]

    # --- prefix -----------------------------------------------------------------------------------
    def prompts(self, batch: Mapping[str, Any]) -> list[str]:
        state = torch.as_tensor(batch[STATE_KEY]).float()
        state = self.normalizer.normalize(STATE_KEY, state.to(self.device))
        state = hide_state_dims(state, self.config.hidden_state_dims, self.config.state_dim)
        bins = discretize_state(state, self.config.n_state_bins)
        tasks = batch["task"]
        tasks = [tasks] if isinstance(tasks, str) else list(tasks)
        return build_prompts(tasks, bins.cpu(), self.config.prompt)

    def embed_prefix(self, batch: Mapping[str, Any]) -> tuple[torch.Tensor, torch.Tensor]:
        device = self.device
        images = camera_slots(batch, self.vlm.num_cameras)
        pixels = prepare_images(images, self.vlm.image_size, self.vlm.image_mean, self.vlm.image_std)
        ids, mask = self.vlm.tokenizer(self.prompts(batch), self.vlm.max_text_tokens)
        return self.vlm.embed_prefix(pixels.to(device), ids.to(device), mask.to(device))

    # --- training ---------------------------------------------------------------------------------
    def sample_time(self, batch_size: int, device) -> torch.Tensor:
        beta = torch.distributions.Beta(
            torch.tensor(self.config.time_beta_alpha), torch.tensor(self.config.time_beta_beta)
        )
        return (beta.sample((batch_size,)) * 0.999 + 0.001).to(device)

    def forward(self, batch: Mapping[str, Any]) -> tuple[torch.Tensor, dict[str, float]]:
        prefix, mask = self.embed_prefix(batch)
        actions = self.normalizer.normalize(
            self.action_key, torch.as_tensor(batch[self.action_key]).to(prefix.device).float()
        )
        actions = F.pad(actions, (0, self.config.max_action_dim - actions.shape[-1]))  # zero-pad to 32
        noise = torch.randn_like(actions)
        tau = self.sample_time(actions.shape[0], actions.device)
        x_tau = tau[:, None, None] * noise + (1 - tau[:, None, None]) * actions
        target = noise - actions
        cond = self.expert.time_condition(tau)
        suffix = self.expert.action_in_proj(x_tau.to(prefix.dtype))
        _, h_s = joint_forward(self.vlm, self.expert, prefix, mask, suffix, cond)
        pred = self.expert.action_out_proj(self.expert.norm(h_s, cond)[0]).float()
        a = self.config.action_dim  # the loss covers the real dimensions only (lerobot's PI05Policy)
        err = ((pred[..., :a] - target[..., :a]) ** 2).mean(-1)  # (B, H)
        valid = torch.ones_like(err, dtype=torch.bool)
        if f"{self.action_key}_is_pad" in batch:
            valid = ~batch[f"{self.action_key}_is_pad"].to(err.device).bool()
        loss = (err * valid).sum() / valid.sum().clamp_min(1)
        return loss, {"loss": float(loss.detach())}

    # --- inference --------------------------------------------------------------------------------
    def velocity(self, x_tau, tau, prefix_kv, prefix_mask) -> torch.Tensor:
        """Expert velocity at ``x_tau`` (B, H, A), time ``tau`` (B,), over the cached prefix K/V."""
        cond = self.expert.time_condition(tau)
        suffix = self.expert.action_in_proj(x_tau)
        _, h_s = joint_forward(self.vlm, self.expert, None, prefix_mask, suffix, cond, prefix_kv=prefix_kv)
        return self.expert.action_out_proj(self.expert.norm(h_s, cond)[0])

    @torch.no_grad()
    def sample_actions(self, batch, generator=None) -> torch.Tensor:
        """10 Euler steps from noise at tau = 1 to actions at tau = 0, prefix K/V computed once."""
        prefix, mask = self.embed_prefix(batch)
        _, _, kv = joint_forward(self.vlm, None, prefix, mask, None, None, return_kv=True)
        b, k = prefix.shape[0], self.config.num_inference_steps
        x = torch.randn(
            (b, self.chunk_size, self.config.max_action_dim), generator=generator, dtype=torch.float32
        )
        x = x.to(device=prefix.device, dtype=prefix.dtype)
        dt = -1.0 / k
        for step in range(k):
            tau = torch.full((b,), 1.0 + step * dt, device=x.device, dtype=x.dtype)
            x = x + dt * self.velocity(x, tau, kv, mask)
        return x[..., : self.config.action_dim]

    # --- checkpoints ------------------------------------------------------------------------------
    def save_extra(self, folder: Path) -> None:
        save_tokenizer(self.vlm.tokenizer, folder)

    @classmethod
    def config_for_loading(cls, config: Pi05Config, folder: Path) -> Pi05Config:
        config = config_without_weights(config, folder)
        config.checkpoint = None  # the checkpoint's own weights replace the release's
        return config

    def parameter_breakdown(self) -> dict[str, int]:
        return {
            "vision": count_parameters(self.vlm.vision_tower),
            "projector": count_parameters(self.vlm.multi_modal_projector),
            "gemma": count_parameters(self.vlm.language_model),
            "action_expert": count_parameters(self.expert),
        }
