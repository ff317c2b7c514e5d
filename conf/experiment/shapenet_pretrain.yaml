# @package _global_
# the paper's pretraining: ShapeNet (MeshGPT's preprocessing), 12x768, lr 1e-4 with warm-up
defaults:
  - override /data: shapenet_meshgpt
  - override /model: paper
  - override /trainer: gpu
  - override /logger: wandb

task_name: shapenet_pretrain
data:
  context: 8192
  rows_per_batch: 8       # packed rows per GPU step (~60 sequences of ~1k tokens)
  num_workers: 4
  preprocess_workers: 16
module:
  lr: 1.0e-4
  warmup_steps: 2000
trainer:
  max_steps: 300000
