# @package _global_
# OpenVLA at CPU scale: the Prismatic design (DINOv2-style + SigLIP-style timm ViTs fused channel-wise,
# fused-GELU MLP projector, Llama) at u0_tiny's backbone size, one action per inference as 13 tokens.
# Budget (batch, steps, lr, schedule) = u0_tiny's, so the comparison is fair.
name: openvla_tiny
train:
  steps: 2000
  batch_size: 16
  lr: 3.0e-4
  save_every: 500
  augment:                 # OpenVLA's image_aug: random crop of 90 % area (95 % side) + colour jitter
    # Off at CPU scale (on at paper scale): from random init it kept the vision tower from learning.
    # u0_tiny, 2000 x 16 samples: images moved the action 0.008 with it, 0.076 without; GotoChargeStation
    # 0/8 with it, 6/8 without (docs/study/levers.md). `train.augment.enabled=true` restores it.
    enabled: false
    crop_scale: 0.949
    brightness: 0.2
    contrast: 0.2
    saturation: 0.2
    hue: 0.05
policy:
  kind: openvla
  chunk_size: 1
  n_action_steps: 1
  action_dim: 13
  n_bins: 256
  action_vocab_end: null     # byte tokenizer (259 ids) + 256 action ids = the LM vocab (515)
  normalization:
    action: q01_q99
  backbone:
    name: prismatic_tiny
    max_text_tokens: 176     # bytes: the prompt template (~47) + the longest USIM instruction (~100)
    num_cameras: 2
    tune_vision: true
    tune_lm: true
