# @package _global_
# fine-tune the pretrained model on ShapeNet's bench category (module.pretrained=.../last.ckpt)
defaults:
  - shared/shapenet_finetune
  - _self_

task_name: shapenet_finetune_bench
data:
  filter_categories: [bench]
