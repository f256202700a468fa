# @package _global_
# pi0.5 at CPU scale: a PaliGemma-style prefix (u0_tiny's widths: 64-d SigLIP, 128-d 2-layer Gemma,
# byte tokenizer) and a 64-d 2-layer Gemma action expert with adaRMS time conditioning, shared attention,
# H = 16, 10 Euler steps, quantile normalisation, the state as 256-bin text in the prompt.
# Budget (batch, steps, lr, schedule) = u0_tiny's, so the comparison is fair.
name: pi05_tiny
train:
  steps: 2000
  batch_size: 16
  lr: 3.0e-4
  save_every: 500
  augment:                 # as recipe=pi05 (openpi's augmentation)
    # Off at CPU scale (on at paper scale): from random init it kept the vision tower from learning.
    # u0_tiny, 2000 x 16 samples: images moved the action 0.008 with it, 0.076 without; GotoChargeStation
    # 0/8 with it, 6/8 without (docs/study/levers.md). `train.augment.enabled=true` restores it.
    enabled: false
    crop_scale: 0.95
    brightness: 0.3
    contrast: 0.4
    saturation: 0.5
    hue: 0.0
policy:
  kind: pi05
  chunk_size: 16
  n_action_steps: 1          # receding horizon
  num_inference_steps: 10
  action_dim: 13
  max_action_dim: 32
  state_dim: 29
  n_state_bins: 256
  hidden_state_dims: [5, 6, 7, 8, 9, 10, 11, 12, 18, 19, 20, 21, 22, 23]  # as u0_tiny: pwm + velocities
  normalization:
    observation.state: q01_q99
    action: q01_q99
  backbone:
    name: paligemma_tiny
    num_cameras: 2
    max_text_tokens: 256     # bytes: the 29 state integers take ~115
    tune_vision: true
    tune_lm: true
  action_expert:
    name: gemma_expert_tiny
