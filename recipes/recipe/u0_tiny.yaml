# @package _global_
# U0 at CPU scale: the same code path as u0_full with a random-init 128-d Eagle-style backbone
# (16 vision tokens per camera), a 4-block DiT and the CAP head scaled to the width.
name: u0_tiny
train:
  steps: 2000
  batch_size: 16
  lr: 3.0e-4
  save_every: 500
  augment:                 # GR00T N1.5's / the authors' data config: random crop 95 % + colour jitter
    # Off at CPU scale (on at paper scale): from random init it kept the vision tower from learning.
    # u0_tiny, 2000 x 16 samples: images moved the action 0.008 with it, 0.076 without; GotoChargeStation
    # 0/8 with it, 6/8 without (docs/study/levers.md). `train.augment.enabled=true` restores it.
    enabled: false
    crop_scale: 0.95
    brightness: 0.3
    contrast: 0.4
    saturation: 0.5
    hue: 0.08
policy:
  kind: u0
  chunk_size: 16
  n_action_steps: 16
  num_inference_steps: 4
  max_state_dim: 64
  max_action_dim: 32
  embodiment_id: 0
  action_head_checkpoint: null   # a GR00T-format folder to initialise the DiT from (docs/u0.md)
  state_transform: sincos
  # State dims the policy never reads: pwm [5:13] (the commands just sent) and the velocities dvl_v, imu_av
  # [18:24]. A small BC policy copies them instead of looking (scripts/state_reliance.py, levers.md).
  hidden_state_dims: [5, 6, 7, 8, 9, 10, 11, 12, 18, 19, 20, 21, 22, 23]
  normalization:
    observation.state: identity
    action: min_max
    observation.target_pose: min_max
  backbone:
    name: tiny
    checkpoint: null       # a GR00T-format folder with the backbone weights
    # One id per word (u0/tokenizer.py WordTokenizer, no files): GR00T's prompt is ~70 ids instead of
    # ~190 bytes, and the LM, the DiT's VL attention and the CAP head all run over it. null = bytes.
    tokenizer: words
    tune_vision: true
    tune_lm: true
  sensor_encoder:
    name: category_mlp
    hidden_dim: 128
    num_embodiments: 2
  action_expert:
    name: flow_dit
    num_layers: 4
    num_heads: 4
    head_dim: 32
    output_dim: 128
    hidden_size: 128
    num_future_tokens: 8
    num_embodiments: 2
    max_seq_len: 64
    vl_layers: 1
    vl_head_dim: 32
    dropout: 0.0
  head:
    name: cap
    weight: 1.0
    dropout: 0.0
    # At 128-d the authors' ratios (D/2, D/4 | D/8 | D/8, D/16) leave 16- and 8-wide MLP layers that learn
    # slowly from scratch; twice the authors' ratios keep the same structure and learn ~3x faster.
    conv_dims: [128, 64]
    att_dim: 32
    mlp_dims: [64, 32]
