# the demo model: trains on a CPU in minutes
n_layer: 4
n_head: 4
n_embd: 256
max_seq_len: ${data.context}
dropout: 0.0
attention: auto
grammar_state: false   # true: the grammar state (next kind, labels left, vertices, allowed edge labels, split vertex position) as an input embedding
state_fields: 8        # with grammar_state: how many of its fields the model reads (5: no position; 4: no allowed edge labels either)
