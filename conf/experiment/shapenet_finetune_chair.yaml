# @package _global_
# fine-tune the pretrained model on one category at lr 1e-5
defaults:
  - shapenet_pretrain
  - _self_

task_name: shapenet_finetune_chair
data:
  filter_categories: [chair]
module:
  pretrained: ???          # set module.pretrained=/path/to/pretrain/last.ckpt
  lr: 1.0e-5
  warmup_steps: 200
trainer:
  max_steps: 50000
