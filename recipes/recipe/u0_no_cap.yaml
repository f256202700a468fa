# @package _global_
# u0_full without the CAP head: GR00T N1.5 fine-tuned with the same data and settings (ablation).
defaults:
  - u0_full
name: u0_no_cap
policy:
  head: null
