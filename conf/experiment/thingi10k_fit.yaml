# @package _global_
# the paper's collection fit: ~100 Thingi10K objects, memorized by the 12x768 model
defaults:
  - override /data: mesh_folder
  - override /model: paper
  - override /trainer: gpu
  - override /logger: wandb

task_name: thingi10k_fit
data:
  n_augment: 0
  val_fraction: 0.0
  context: 16384
  max_tokens: 16384
  source:
    max_faces: 2000
module:
  lr: 1.0e-4
  warmup_steps: 500
trainer:
  max_steps: 100000
  limit_val_batches: 0
callbacks:
  checkpoint:
    monitor: null
