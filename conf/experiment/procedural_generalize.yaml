# @package _global_
# Does the model make NEW furniture? Trains on 4,000 procedural shapes (1,000 per category,
# seeds 0-999, one augmented copy each) and samples every category during training
# (SampleMetrics against the val split) and 64 shapes at the end, to be evaluated against
# held-out seeds with `armesh evaluate --reference procedural:100000:16 --train CACHE`.
# The model reads the grammar's state (model.grammar_state: section 8 of
# experiments/results/procedural_generalize.md, the best of the A/B studies there).
# 9,000 steps: 1 h 33 min on a 2-core bf16 CPU (section 11: 0.5-0.8 s per step with the
# per-document CPU attention) and 1 h 33 min on a 2-core AVX2-only CPU that trains in fp32
# (section 16, SampleMetrics at every third validation: steps 3,000, 6,000 and 9,000; the
# model does not depend on it); resumes from the newest last.ckpt of this task.
# On a GPU: trainer=gpu model=paper (and more steps).
defaults:
  - /callbacks@callbacks.sample_metrics: sample_metrics
  - /callbacks@callbacks.sample_at_end: sample_at_end
  - override /data: procedural
  - override /model: small
  - override /trainer: cpu
  - override /logger: csv

model:
  grammar_state: true

task_name: procedural_generalize
ckpt_path: last
data:
  source:
    n_per_category: 1000
    seed: 0
  n_augment: 1
  vocab_size: 2048
  context: 2048
  max_tokens: 2048
trainer:
  max_steps: 9000
  val_check_interval: 1000
  precision: bf16-mixed  # AMX/AVX512-BF16 CPUs: 1.2-1.7x the tokens/s of fp32, same losses
  limit_val_batches: 8
module:
  lr: 1.0e-3
  warmup_steps: 200
callbacks:
  sample_metrics:
    every_n_validations: 3  # a pass is about 2 min on 2 cores; nine of them put fp32 hosts near 2 h (section 15)
    n_samples: 16
    n_reference: 64
  sample_at_end:
    n_samples: 64
sampling:
  top_p: 0.9             # fixed before the run (the demo's setting), never tuned on held-out shapes
  # cooler draws until the shape has 24 vertices: chosen on the VAL split, never on the
  # held-out shapes (section 12 of experiments/results/procedural_generalize.md)
  coarse_temperature: 0.5
  coarse_vertices: 24
