# Base of every training run. A recipe (recipes/recipe/<name>.yaml, picked with `recipe=<name>`) names
# the policy's parts and overrides what it needs; any key can be overridden on the command line
# (`train.steps=200 data.root=/data/usim`). The resolved config is saved in the run folder and in every
# checkpoint's config.json.
defaults:
  - _self_
  - recipe: u0_tiny
  - override hydra/job_logging: stdout
  - override hydra/hydra_logging: disabled

name: ???            # set by the recipe; names the default output folder
seed: 0
output_dir: null     # default: outputs/train/<name>-<timestamp>
resume: false        # continue the run in output_dir from its last checkpoint (same step, same data order)
logger: wandb        # wandb (WANDB_MODE / wandb.mode, offline by default) | none

wandb:
  project: u0
  entity: null
  mode: offline

data:
  root: ???          # a USIM LeRobot v3 dataset folder (with meta/split.json)
  repo_id: usim
  train_split: train
  test_split: test
  video_backend: pyav          # pyav decodes safely in DataLoader workers (REFERENCE §9)
  num_workers: 2
  worker_start_method: forkserver   # never fork after decoding video in the main process
  cache_items: false           # keep decoded items in memory (small datasets read many times)
  frame_cache: false           # decode each camera once into a uint8 memmap (u0/training/frame_cache.py)
  balance_by: null             # an episode field of meta/usim_episodes.jsonl (task_id, category): sample its groups evenly
  balance_power: 1.0           # group mass ~ frames^(1 - power): 1 = every group equally, 0 = every frame equally
  group_weights: null          # group -> mass multiplier after balancing, e.g. {navigation: 2} with balance_by=category

train:
  steps: 1000
  batch_size: 32               # global: split over processes and accumulation steps
  gradient_accumulation_steps: 1
  lr: 1.0e-4
  min_lr_ratio: 0.0
  weight_decay: 1.0e-5
  betas: [0.95, 0.999]
  eps: 1.0e-8
  warmup_ratio: 0.05
  vision_lr_scale: 1.0         # the vision towers' lr = lr x this (u0/training/loop.py: param_groups)
  grad_clip: 1.0
  mixed_precision: auto        # auto (bf16 on GPUs that have it, else fp32) | no | bf16 | fp16
  ema: null                    # e.g. 0.999
  save_every: 500
  keep_last: 2
  log_every: 10
  progress: true
  cpu_threads: null            # torch intra-op threads (null = torch's default); 1 on shared/oversubscribed CPUs
  stop_at_step: null           # end this session early at a step (with a checkpoint); resume later
  augment:                     # training-only image augmentation (u0/training/augment.py); recipes turn it on
    enabled: false
    crop_scale: 0.95           # random crop to 95 % of each side
    brightness: 0.3            # colour jitter (torchvision ColorJitter factors)
    contrast: 0.4
    saturation: 0.5
    hue: 0.08

eval:
  enabled: true                # offline APE on the test split at the end (ape.md / ape.json)
  batch_size: 32
  frame_stride: 1
  max_frames: null
  seed: 0

policy: ???

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
