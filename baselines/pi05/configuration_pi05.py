"""pi0.5 configuration: PaliGemma-style VLM over the prefix, a smaller Gemma action expert over the
noisy action suffix, one attention shared per layer (openpi's design; REFERENCE §4)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from u0.backbones.eagle import EAGLE_VISION, TINY_VISION

# Published sizes: SigLIP so400m/14 at 224 px (256 tokens per image), Gemma 2B, Gemma 300M expert.
SIGLIP_SO400M = dict(EAGLE_VISION)  # the same published SigLIP tower as U0's Eagle backbone
GEMMA_2B = dict(
    vocab_size=257152,
    hidden_size=2048,
    intermediate_size=16384,
    num_hidden_layers=18,
    num_attention_heads=8,
    num_key_value_heads=1,
    head_dim=256,
    max_position_embeddings=8192,
    rms_norm_eps=1e-6,
    hidden_act="gelu_pytorch_tanh",
)
GEMMA_300M = dict(
    hidden_size=1024,
    intermediate_size=4096,
    num_hidden_layers=18,
    num_attention_heads=8,
    num_key_value_heads=1,
    head_dim=256,
    rms_norm_eps=1e-6,
    hidden_act="gelu_pytorch_tanh",
)
# Tiny (CPU): the vision tower and LM widths of u0_tiny (64-d SigLIP, 128-d 2-layer LM, byte vocab) and a
# half-width expert, as the 300M expert is about half of Gemma 2B's width.
SIGLIP_TINY = dict(TINY_VISION)  # exactly u0_tiny's vision tower: the comparison stays fair by construction
GEMMA_TINY = dict(
    vocab_size=259,
    hidden_size=128,
    intermediate_size=256,
    num_hidden_layers=2,
    num_attention_heads=4,
    num_key_value_heads=1,
    head_dim=32,
    max_position_embeddings=1024,
    rms_norm_eps=1e-6,
    hidden_act="gelu_pytorch_tanh",
)
GEMMA_EXPERT_TINY = dict(
    hidden_size=64,
    intermediate_size=128,
    num_hidden_layers=2,
    num_attention_heads=4,
    num_key_value_heads=1,
    head_dim=32,
    rms_norm_eps=1e-6,
    hidden_act="gelu_pytorch_tanh",
)


@dataclass
class PaliGemmaConfig:
    vision: dict[str, Any] = field(default_factory=lambda: dict(SIGLIP_SO400M))
    text: dict[str, Any] = field(default_factory=lambda: dict(GEMMA_2B))
    num_cameras: int = 2
    max_text_tokens: int = 200  # openpi's pi0.5 max_token_len
    tokenizer: str | None = None  # None: the checkpoint's (paper) or bytes (tiny)
    checkpoint: str | None = None  # local PaliGemma folder (HF layout) for the prefix side
    tune_vision: bool = True
    tune_lm: bool = False  # the authors' USIM baseline freezes the LLM


@dataclass
class GemmaExpertConfig:
    """The action expert: Gemma layers whose norms are adaptive (adaRMS, conditioned on the time)."""

    gemma: dict[str, Any] = field(default_factory=lambda: dict(GEMMA_300M))
    action_dim: int = 13
    min_period: float = 4e-3  # sin/cos time embedding periods (openpi)
    max_period: float = 4.0


@dataclass
class Pi05Config:
    chunk_size: int = 16  # H, as in the authors' USIM baseline (openpi's default is 50)
    n_action_steps: int = 1  # receding horizon: execute the first action, infer again
    num_inference_steps: int = 10  # Euler steps from tau = 1 (noise) to tau = 0 (data)
    action_dim: int = 13
    max_action_dim: int = 32  # openpi/lerobot pad actions to 32 (the release's action_in_proj is 32 -> 1024)
    state_dim: int = 29
    n_state_bins: int = 256
    hidden_state_dims: list[int] = field(default_factory=list)  # never written into the prompt (U0's)
    prompt: str = "Task: {task}, State: {state};\nAction: "
    time_beta_alpha: float = 1.5  # tau ~ Beta(1.5, 1) * 0.999 + 0.001 (openpi)
    time_beta_beta: float = 1.0
    normalization: dict[str, str] = field(
        default_factory=lambda: {"observation.state": "q01_q99", "action": "q01_q99"}
    )
    backbone: dict[str, Any] = field(default_factory=lambda: {"name": "paligemma_tiny"})
    action_expert: dict[str, Any] = field(default_factory=lambda: {"name": "gemma_expert_tiny"})
    # A local lerobot pi05 checkpoint folder (model.safetensors, e.g. pi05_base) that initialises the whole
    # model -- PaliGemma and the expert -- strictly (baselines.pi05.modeling_pi05.PI05_PREFIXES).
    checkpoint: str | None = None
