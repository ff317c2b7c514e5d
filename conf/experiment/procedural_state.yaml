# @package _global_
# procedural_generalize with the grammar's state as an input embedding (model.grammar_state:
# the next token's kind, the triangle and edge labels the split vertex's star still needs,
# the vertex count). Everything else is procedural_generalize's, so the two compare.
defaults:
  - procedural_generalize

task_name: procedural_state
model:
  grammar_state: true
