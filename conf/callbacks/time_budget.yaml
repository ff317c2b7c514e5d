# add to a run with: +callbacks@callbacks.time_budget=time_budget callbacks.time_budget.minutes=M
# times the first steps, then ends the run (cosine schedule included) within M minutes
_target_: armesh.callbacks.TimeBudget
minutes: ???
measure_steps: 50
skip_steps: 10       # compilation and warm-up steps are not timed
margin: 0.1          # share of the budget kept for validation and the end of the run
