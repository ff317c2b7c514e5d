# @package _global_
# fine-tune the pretrained model on ShapeNet's lamp category (module.pretrained=.../last.ckpt)
defaults:
  - shared/shapenet_finetune
  - _self_

task_name: shapenet_finetune_lamp
data:
  filter_categories: [lamp]
