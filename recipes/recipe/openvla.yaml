# @package _global_
# OpenVLA 7B (paper scale): DINOv2 ViT-L/14-reg4 + SigLIP so400m/14 at 224 px, fused-GELU projector,
# Llama 2 7B; actions = 256 bins on token ids 31744..31999. Weights and tokenizer come from a local
# OpenVLA checkpoint folder in this module's (= the released checkpoint's) naming:
#   python train.py recipe=openvla data.root=/data/usim policy.backbone.checkpoint=/ckpt/openvla-7b
# The paper fine-tunes OpenVLA with LoRA rank 32 at lr 5e-4; this rebuild has no LoRA (peft is not a
# dependency): tune_vision=false and full LM fine-tuning at the same lr is the closest setting here.
name: openvla
train:
  steps: 50000
  batch_size: 256
  lr: 5.0e-4
  weight_decay: 0.0
  warmup_ratio: 0.0
  mixed_precision: bf16
  save_every: 5000
data:
  num_workers: 8
policy:
  kind: openvla
  chunk_size: 1
  n_action_steps: 1
  action_dim: 13
  n_bins: 256
  action_vocab_end: 32000
  normalization:
    action: q01_q99
  backbone:
    name: prismatic
    dino: vit_large_patch14_reg4_dinov2
    siglip: vit_so400m_patch14_siglip_224
    image_size: 224
    num_cameras: 2
    checkpoint: null         # local OpenVLA folder (weights + Llama tokenizer); null = random init
    tokenizer: null
    max_text_tokens: 64
    tune_vision: false
    tune_lm: true
