# @package _global_
# GR00T N1.5 (paper scale): u0_full's Eagle 2.5 + DiT without CAP, GR00T's data recipe (raw state
# min-max, padded to 64 / 32 with masks) and its fine-tune defaults: batch 32, lr 1e-4, wd 1e-5,
# warmup 5 %, cosine, AdamW betas (0.95, 0.999), bf16. Weights from a local GR00T N1.5 folder:
#   python train.py recipe=groot_n15 data.root=/data/usim policy.backbone.checkpoint=/ckpt/gr00t-n1.5
# Same budget as U0 in samples seen: u0_full is 50k steps x 256 = 12.8M samples = 400k steps x 32.
defaults:
  - u0_full
name: groot_n15
train:
  steps: 400000
  batch_size: 32
  lr: 1.0e-4
  weight_decay: 1.0e-5
  betas: [0.95, 0.999]
  warmup_ratio: 0.05
  save_every: 20000
policy:
  kind: groot_n15
  state_transform: identity
  normalization:
    observation.state: min_max
    action: min_max
    observation.target_pose: null
  head: null
