# @package _global_
# what the per-category fine-tunes (experiment/shapenet_finetune_*.yaml) share:
# the pretrained model, fine-tuned on one category at lr 1e-5
defaults:
  - /experiment/shapenet_pretrain
  - _self_

pretrained: ???            # set module.pretrained=/path/to/pretrain/last.ckpt
module:
  # through an interpolation: a ??? merged over train.yaml's null would leave the null
  pretrained: ${pretrained}
  lr: 1.0e-5
  warmup_steps: 200
trainer:
  max_steps: 50000
