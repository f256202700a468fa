# The micro study with every model of the cpu preset's list and one intermediate budget point (the
# training stop/resume snapshot): the slow end-to-end test (tests/test_study.py, `make test-all`).
defaults: micro
name: micro_all
models:
  - u0_tiny
  - u0_tiny_no_cap
  - groot_n15_tiny
  - pi05_tiny
  - openvla_tiny
  - openvla_oft_tiny
  - lerobot_act
budget:
  fractions: [0.5, 1.0]
