# the paper's model: 12 layers, width 768, 12 heads
n_layer: 12
n_head: 12
n_embd: 768
max_seq_len: ${data.context}
dropout: 0.0
attention: auto
grammar_state: false   # true: the grammar state (next kind, labels left, vertices, allowed edge labels, split vertex position) as an input embedding
state_fields: 8        # with grammar_state: how many of its fields the model reads (5: no position; 4: no allowed edge labels either)
