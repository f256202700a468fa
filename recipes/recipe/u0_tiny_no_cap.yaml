# @package _global_
# u0_tiny without the CAP head (ablation): no CAP parameters, no CAP loss.
defaults:
  - u0_tiny
name: u0_tiny_no_cap
policy:
  head: null
