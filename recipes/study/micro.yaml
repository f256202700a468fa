# The study at test scale (the fast end-to-end test, tests/test_study.py): 2 tasks, 2 two-second episodes
# each, 20 training steps, 1 trial per task capped at 30 control steps, and the two models the CAP
# ablation compares, so every table has cells. Proves the chain and the tables, not the models. Its cost
# is the subprocesses' start-up (importing torch/transformers/diffusers), not their work: one budget point
# (the final model) and two models keep it to 7 commands. All study models and an intermediate budget
# point at this scale: micro_all.yaml.
defaults: cpu
name: micro
image_size: 32
collect:
  preset: usim_mini
  tasks: [GotoChargeStation, FollowBoat]
  episodes: 2
  max_duration_s: 2.0
  test_fraction: 0.5
models: [u0_tiny, u0_tiny_no_cap]
train:
  steps: 20
  batch_size: 4
  # the cpu preset's weighted sampler, over this preset's two tasks (its weights name all twenty)
  overrides: [data.balance_by=task_id, "data.group_weights={GotoChargeStation:3}"]
budget:
  fractions: [1.0]
  trials: 1
offline:
  frame_stride: 4
  max_frames: 16
eval:
  tasks: GotoChargeStation,FollowBoat
  trials: 1
  max_steps: 30
run:
  workers: 1
  videos: 0
