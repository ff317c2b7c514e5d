# the demo model: trains on a CPU in minutes
n_layer: 4
n_head: 4
n_embd: 256
max_seq_len: ${data.context}
dropout: 0.0
attention: auto
grammar_state: false   # true: the grammar state (next kind, labels left, vertices) as an input embedding
