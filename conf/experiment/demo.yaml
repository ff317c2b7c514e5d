# @package _global_
# the README's main job: the paper's fitting experiment in miniature. A small model
# learns a collection of 24 procedural shapes (6 per category, no augmentation) on a CPU
# in minutes, then samples 32 shapes (8 per category) and writes their contact sheet.
# It shows fitting, not generalization (+experiment=procedural_generalize does that).
defaults:
  - /callbacks@callbacks.sample_at_end: sample_at_end
  - override /data: procedural
  - override /model: small
  - override /trainer: cpu
  - override /logger: csv

task_name: demo
data:
  source:
    n_per_category: 6
  n_augment: 0
  vocab_size: 2048
  context: 2048
  max_tokens: 2048
trainer:
  max_steps: 550
  val_check_interval: 150
  limit_val_batches: 2
callbacks:
  checkpoint:
    save_top_k: 0        # the collection is all training (no val split to rank by): last.ckpt only
module:
  lr: 1.0e-3
  warmup_steps: 20
sampling:
  top_p: 0.9             # a fitted model is near-deterministic: the 10% tail only derails it
