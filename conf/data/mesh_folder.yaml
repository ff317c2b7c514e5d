# any folder of OBJ/PLY/OFF/STL/GLB meshes; category = first subfolder name
defaults:
  - common
  - _self_
source:
  _target_: armesh.data.sources.mesh_folder
  path: ???                  # set data.source.path=/path/to/meshes
  max_faces: 800
  simplify_over_budget: true
categories: [none]
conditional: false
