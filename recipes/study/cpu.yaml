# The CPU reproduction study (`make study`, scripts/study.py): the paper's five models at CPU scale on the
# same data, image size, seed and samples seen, scored by the paper's protocol. Everything outside `run:`
# is the study's identity: it is hashed into the output folder name, so results of different configs
# never mix. Override any key on the command line: `python scripts/study.py preset=cpu train.steps=4000`.
name: cpu
seed: 0
image_size: 64                 # camera images (collection and evaluation alike)
# What the eight thruster commands mean (usim.robot.control_modes): manual = the paper's action, straight to
# the thrusters; damped = a pilot's commands, to which the vehicle's flight controller adds the experts'
# velocity damping (as ArduSub on a BlueROV2). In damped, the collected data is relabelled once
# (scripts/pilot_labels.py, into data-<key>-damped-<hash>/), every model learns and is scored offline on
# the relabelled copy and drives the damped vehicle in closed loop (docs/study/levers.md, 22nd sitting)
control_mode: manual
collect:                       # python -m usim.collect
  preset: usim_cpu             # 1138 episodes over all twenty tasks in the paper's category shares
  tasks: null                  # null = all of the preset's
  episodes: null               # null = the preset's quotas
  max_duration_s: null
  test_fraction: 0.1           # share of each task's episodes held out (offline APE): ~110 episodes, ~37K frames
models:                        # recipes/recipe/<name>.yaml or recipes/lerobot/<name>.yaml, in this order
  - u0_tiny
  - u0_tiny_no_cap
  - groot_n15_tiny
  - pi05_tiny
  - openvla_tiny
  - openvla_oft_tiny
  - lerobot_act                # recipes/lerobot/lerobot_act.yaml: lerobot-train --policy.type=act
train:                         # the same budget for every model: steps x batch_size samples seen
  # 320,000 samples (1.25x the 16,000 x 16 of 2026-12-22 in about the same time): batch 32 runs u0_tiny
  # at ~1.25x the samples/s of batch 16 on 2 cores (137 against 110, compute only; docs/study/speed.md)
  steps: 10000
  batch_size: 32
  # extra train.py key=value for every model (e.g. train.ema=0.999). Tasks are drawn by weight, not by
  # their share of the frames (u0/training/loop.py make_sampler): a navigation task 6, the transport and
  # tracking tasks 3, a grasping task 1 (the twelve grasping tasks share one skill). So a navigation task
  # gets 6/54 = 11.1 % of the samples (~35,600; its 3.9 % of the frames would give ~10,000): the samples
  # per navigation task moved navigation most (docs/study/levers.md). lerobot-train has no such sampler:
  # the ACT row samples frames uniformly.
  overrides:
    - train.lr=4.2e-4          # the recipes' 3e-4 at batch 16, scaled by sqrt(2) for batch 32
    - data.balance_by=task_id
    - "data.group_weights={GotoChargeStation:6,GotoWaterTower:6,InspectPipe-Pool:6,InspectPipe-Sea:6,\
      ScanShip-Ancient:6,ScanShip-Modern:6,TransferRed-Shallow:3,FollowBoat:3}"
  per_model: {}                # recipe -> extra key=value (a lever tried on one model)
budget:                        # offline APE + closed-loop SR at fractions of one model's budget
  model: u0_tiny
  fractions: [0.25, 0.5, 1.0]
  trials: 4                    # trials per task at the intermediate points (1.0 reuses the main eval)
offline:                       # python -m sim_eval.offline, test split
  frame_stride: 2
  max_frames: 0
eval:                          # python -m sim_eval, each model in its paper control loop (mode=auto)
  tasks: all
  trials: 8                    # per task, on the evaluation seeds (usim.seeds.eval_seed)
  max_steps: 0                 # 0 = the task's own time limit (the paper's protocol)
  # recipe -> actions per inference in chunk mode (absent: the policy's own, all 16). Every model that
  # plays chunks executes 8 of its 16 actions, inference every 0.8 s instead of the paper's 1.6 s: on
  # u0_tiny at this preset, 8 against 16 gave navigation 13/48 against 7/48 on fresh starts (seed_base=1,
  # where it was chosen) and 16/48 against 12/48 on the evaluation seeds (docs/study/levers.md, fifteenth
  # sitting). lerobot_act plays its own queue: --policy.n_action_steps=8 in recipes/lerobot/.
  execute_steps: {u0_tiny: 8, u0_tiny_no_cap: 8, groot_n15_tiny: 8, openvla_oft_tiny: 8}
  mode: {}                     # recipe -> chunk | receding | async | ensemble (empty: the paper's, mode=auto)
  ensemble_coeff: 0.01         # ensemble mode: ACT's m, w_i = exp(-m i) with i = 0 the oldest prediction
run:                           # how to run, not what: not part of the identity
  workers: 2                   # collection and evaluation processes
  train_threads: 2             # torch intra-op threads while training (stages run one at a time)
  # lerobot-train's data loader processes (lerobot_act). 0 on 2 cores: with 1, the decoding process
  # slowed the update 0.57 -> 1.00 s a step (31 against 40 samples/s, 2026-12-25); more cores, raise it
  lerobot_workers: 0
  eval_threads: 1              # OMP/MKL threads of evaluation and APE processes (0 = torch's default)
  videos: 1                    # recorded trials per task
  nice: 0
  echo: true                   # copy each stage's output to the console (always in logs/<stage>.log)
  # true: key the simulator by its sources alone, as before 2026-12-24 (the engine's version joined the
  # key then), so a study folder made before that resumes; only with the MuJoCo its data was made with
  legacy_sim_key: false
