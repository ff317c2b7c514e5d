# @package _global_
# fine-tune the pretrained model on ShapeNet's chair category (module.pretrained=.../last.ckpt)
defaults:
  - shared/shapenet_finetune
  - _self_

task_name: shapenet_finetune_chair
data:
  filter_categories: [chair]
