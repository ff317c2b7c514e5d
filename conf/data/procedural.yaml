# the embedded default: procedural furniture made by armesh itself
defaults:
  - common
  - _self_
source:
  _target_: armesh.data.sources.procedural
  n_per_category: 100
  seed: 0
