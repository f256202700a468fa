# @package _global_
# U0 at CPU scale: the same code path as u0_full with a random-init 128-d Eagle-style backbone
# (4 vision tokens per camera), a 4-block DiT and the CAP head scaled to the width.
name: u0_tiny
train:
  steps: 2000
  batch_size: 16
  lr: 3.0e-4
  save_every: 500
policy:
  kind: u0
  chunk_size: 16
  n_action_steps: 16
  num_inference_steps: 4
  max_state_dim: 64
  max_action_dim: 32
  embodiment_id: 0
  state_transform: sincos
  normalization:
    observation.state: identity
    action: min_max
    observation.target_pose: min_max
  backbone:
    name: tiny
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
