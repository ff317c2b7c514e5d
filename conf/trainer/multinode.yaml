defaults:
  - ddp
  - _self_
num_nodes: 2      # with SLURM or torchrun setting MASTER_ADDR / NODE_RANK
