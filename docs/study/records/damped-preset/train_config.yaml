name: u0_tiny
seed: 0
output_dir: /work/main/outputs/study/train/u0_tiny-e87af93e15
resume: false
logger: none
wandb:
  project: u0
  entity: null
  mode: offline
data:
  root: /work/main/outputs/study/data-901c61465b-damped-411c83
  repo_id: usim
  train_split: train
  test_split: test
  video_backend: pyav
  num_workers: 0
  worker_start_method: forkserver
  cache_items: false
  frame_cache: true
  balance_by: task_id
  balance_power: 1.0
  group_weights:
    GotoChargeStation: 6
    GotoWaterTower: 6
    InspectPipe-Pool: 6
    InspectPipe-Sea: 6
    ScanShip-Ancient: 6
    ScanShip-Modern: 6
    TransferRed-Shallow: 3
    FollowBoat: 3
train:
  steps: 10000
  batch_size: 32
  gradient_accumulation_steps: 1
  lr: 0.00042
  min_lr_ratio: 0.0
  weight_decay: 1.0e-05
  betas:
  - 0.95
  - 0.999
  eps: 1.0e-08
  warmup_ratio: 0.05
  vision_lr_scale: 1.0
  grad_clip: 1.0
  mixed_precision: auto
  ema: null
  save_every: 500
  keep_last: 2
  log_every: 10
  progress: false
  cpu_threads: 2
  stop_at_step: null
  augment:
    enabled: false
    crop_scale: 0.95
    brightness: 0.3
    contrast: 0.4
    saturation: 0.5
    hue: 0.08
eval:
  enabled: false
  batch_size: 32
  frame_stride: 1
  max_frames: null
  seed: 0
policy:
  kind: u0
  chunk_size: 16
  n_action_steps: 16
  num_inference_steps: 4
  max_state_dim: 64
  max_action_dim: 32
  embodiment_id: 0
  action_head_checkpoint: null
  state_transform: sincos
  hidden_state_dims:
  - 5
  - 6
  - 7
  - 8
  - 9
  - 10
  - 11
  - 12
  - 18
  - 19
  - 20
  - 21
  - 22
  - 23
  normalization:
    observation.state: identity
    action: min_max
    observation.target_pose: min_max
  backbone:
    name: tiny
    checkpoint: null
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
    conv_dims:
    - 128
    - 64
    att_dim: 32
    mlp_dims:
    - 64
    - 32
