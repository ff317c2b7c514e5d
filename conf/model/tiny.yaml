# for tests and smoke runs
n_layer: 2
n_head: 2
n_embd: 32
max_seq_len: ${data.context}
dropout: 0.0
attention: auto
grammar_state: false   # true: the grammar state (next kind, labels left, vertices) as an input embedding
