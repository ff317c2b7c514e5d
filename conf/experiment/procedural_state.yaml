# @package _global_
# Section 8's run of experiments/results/procedural_generalize.md: procedural_generalize
# (which now reads the grammar's state too) at its former 9,000 steps, kept so that run
# can be repeated as it was measured.
defaults:
  - procedural_generalize

task_name: procedural_state
trainer:
  max_steps: 9000
