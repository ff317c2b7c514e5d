defaults:
  - cpu
  - _self_
accelerator: gpu
devices: 1
precision: bf16-mixed
max_steps: 200000
val_check_interval: 2000
