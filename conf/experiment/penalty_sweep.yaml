# @package _global_
# python -m armesh.train -m +experiment=penalty_sweep : one job (and wandb run) per VEF setting
defaults:
  - demo
  - _self_

task_name: penalty_sweep
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      data.penalties: choice([0,1,1],[0,10,1],[1,1,1],[0,0,1])
