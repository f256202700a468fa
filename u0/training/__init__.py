"""Training: dataset opening, the accelerate loop, checkpoints with exact resume, offline APE."""
