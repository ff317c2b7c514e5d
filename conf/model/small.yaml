# the demo model: trains on a CPU in minutes
n_layer: 4
n_head: 4
n_embd: 256
max_seq_len: ${data.context}
dropout: 0.0
attention: auto
