# @package _global_
# fine-tune the pretrained model on ShapeNet's table category (module.pretrained=.../last.ckpt)
defaults:
  - shared/shapenet_finetune
  - _self_

task_name: shapenet_finetune_table
data:
  filter_categories: [table]
