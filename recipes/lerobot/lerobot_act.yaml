# lerobot's ACT as a study row (scripts/study.py): trained by `lerobot-train --policy.type=act` on the
# study's dataset (its train split), with the study's steps x batch size and seed, scored by sim_eval
# through `policy=lerobot:<folder>`. What a lerobot user would train first, with three CPU-scale changes,
# each as a plain lerobot-train option:
#   - no ImageNet download for the ResNet-18 (random init, as every study model);
#   - the study models' 16-step chunk, 8 of it executed per inference like every chunk model of the cpu
#     preset (ACT's default, 100 steps, is 10 s open loop at USIM's 10 Hz, and its VAE encoder over 100
#     actions is most of a CPU step);
#   - width 256 / feed-forward 1024 instead of 512 / 3200 (52M -> ~19M parameters, most in the ResNet).
# Everything else is ACT's default (4 encoder / 1 decoder layers, VAE with KL weight 10, AdamW 1e-5 with
# the backbone at 1e-5, no image augmentation). Extra options per study: train.per_model.lerobot_act=[...].
policy_type: act
args:
  - --policy.pretrained_backbone_weights=null
  - --policy.chunk_size=16
  - --policy.n_action_steps=8
  - --policy.dim_model=256
  - --policy.dim_feedforward=1024
