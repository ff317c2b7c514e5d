# @package data
# the plain face-order baseline: 128 levels, PolyGen/MeshGPT order, 9 ids per triangle (no BPE)
tokenizer: face_order
