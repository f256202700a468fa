# @package _global_
# GR00T N1.5 at CPU scale: u0_tiny_no_cap's parts and budget with GR00T's data recipe (raw state,
# min-max normalised, padded to 64-d; action min-max, padded to 32-d). GR00T's optimiser defaults
# (AdamW betas (0.95, 0.999), wd 1e-5, warmup 5 %, cosine) are recipes/config.yaml's and u0_tiny's.
defaults:
  - u0_tiny_no_cap
name: groot_n15_tiny
policy:
  kind: groot_n15
  state_transform: identity
  normalization:
    observation.state: min_max
    action: min_max
    observation.target_pose: null
  head: null
