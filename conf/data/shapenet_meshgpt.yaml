# ShapeNet as preprocessed by MeshGPT (a pickle of names / vertices / faces per split)
defaults:
  - common
  - _self_
source:
  _target_: armesh.data.sources.shapenet_meshgpt
  path: ???                  # set data.source.path=/path/to/shapenet_meshgpt.pkl
  split: train
n_augment: 10
