# @package _global_
# the README's main job: procedural furniture, a small model, minutes on a CPU
defaults:
  - override /data: procedural
  - override /model: small
  - override /trainer: cpu
  - override /logger: csv

task_name: demo
data:
  source:
    n_per_category: 60
  n_augment: 1
  vocab_size: 2048
  context: 2048
  max_tokens: 2048
trainer:
  max_steps: 300
  val_check_interval: 100
  limit_val_batches: 4
module:
  lr: 1.0e-3
  warmup_steps: 20
