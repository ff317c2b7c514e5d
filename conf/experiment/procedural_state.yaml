# @package _global_
# Section 8's run of experiments/results/procedural_generalize.md: procedural_generalize
# (which now reads the grammar's state too) on its former 2,000 shapes (500 per
# category), 9,000 steps, kept so that run can be repeated as it was measured (its
# samples were drawn with top-p 0.9 alone).
defaults:
  - procedural_generalize

task_name: procedural_state
data:
  source:
    n_per_category: 500
trainer:
  max_steps: 9000
sampling:
  coarse_temperature: null
  coarse_vertices: 0
callbacks:
  sample_metrics:
    every_n_validations: 1  # as section 8 ran (procedural_generalize now samples every third)
